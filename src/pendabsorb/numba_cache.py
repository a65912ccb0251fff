"""A writable numba cache, whatever the file system: fall back to a private temporary directory.

numba caches compiled kernels (``cache=True``) in the first writable place among
``NUMBA_CACHE_DIR``, the package's ``__pycache__`` and the user-wide cache (``~/.cache/numba``).
When none is writable -- a read-only image, a read-only ``HOME`` and a read-only
``NUMBA_CACHE_DIR`` -- every cached kernel fails to *compile* with ``RuntimeError: cannot cache
function ...: no locator available``, so ``pendabsorb simulate`` died and every dashboard page
stayed blank.  :func:`ensure_writable_cache` (called by ``import pendabsorb``, before any module
imports numba) detects that case and points ``NUMBA_CACHE_DIR`` at a fresh private temporary
directory, seeded with the readable cache files already there (numba keys its index by a hash of
the source's content, not its path or time, so copied entries load as they are and nothing is
recompiled), and says so in one log line.

This module imports the standard library only.
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import shutil
import sys
import tempfile
from pathlib import Path

log = logging.getLogger("pendabsorb")

PACKAGE_DIR = Path(__file__).resolve().parent
_state: dict = {"fallback": None}


def _subpath(source_dir: Path) -> str:
    """numba's ``_CacheLocator.get_suitable_cache_subpath`` for the files of ``source_dir``."""
    sub = os.path.abspath(source_dir)
    return "_".join([os.path.split(sub)[-1], hashlib.sha1(sub.encode()).hexdigest()])


def _user_wide(environ) -> Path:
    """numba's user-wide cache directory on Linux (``appdirs.user_cache_dir('numba')``)."""
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "numba"


def _writable(path: Path) -> bool:
    """Whether ``path`` is, or could be created as, a directory we may write into (as numba checks:
    create it, then a temporary file in it)."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _source_dirs() -> list[Path]:
    """Directories of the package holding modules (numba caches per source directory)."""
    return [d for d in [PACKAGE_DIR, *sorted(p for p in PACKAGE_DIR.iterdir() if p.is_dir())]
            if d.name != "__pycache__" and any(d.glob("*.py"))]


def _candidates(d: Path, environ) -> list[Path]:
    """Where numba would cache the kernels of ``d``, in its order of preference."""
    out = []
    if environ.get("NUMBA_CACHE_DIR"):
        out.append(Path(environ["NUMBA_CACHE_DIR"]) / _subpath(d))
    out.append(d / "__pycache__")
    out.append(_user_wide(environ) / _subpath(d))
    return out


def ensure_writable_cache(environ=None) -> str | None:
    """Point numba at a private temporary cache when no cache directory is writable.

    Parameters
    ----------
    environ : mapping, optional
        The environment to read and update (default ``os.environ``).

    Returns
    -------
    str or None
        The fallback directory when one was set up (then ``NUMBA_CACHE_DIR`` names it), else ``None``.
        ``PENDABSORB_NUMBA_FALLBACK=0`` turns the fallback off.
    """
    env = os.environ if environ is None else environ
    if _state["fallback"] is not None:
        return _state["fallback"]
    if env.get("PENDABSORB_NUMBA_FALLBACK", "").strip() == "0":
        return None
    dirs = _source_dirs()
    if all(any(_writable(c) for c in _candidates(d, env)) for d in dirs):
        return None
    tmp = Path(tempfile.mkdtemp(prefix="pendabsorb-numba-"))
    seeded = 0
    for d in dirs:
        dest = tmp / _subpath(d)
        dest.mkdir(parents=True, exist_ok=True)
        for src in _candidates(d, env):
            try:
                files = [f for f in src.iterdir() if f.is_file() and f.suffix != ".pyc"]
            except OSError:
                continue
            for f in files:
                if not (dest / f.name).exists():
                    try:
                        shutil.copy2(f, dest / f.name)
                        seeded += 1
                    except OSError:
                        pass
    owner = os.getpid()
    # removed when the process that made it leaves (forked server workers and Dask workers it
    # started use it meanwhile and leave with os._exit or before it)
    atexit.register(lambda: os.getpid() == owner and shutil.rmtree(tmp, ignore_errors=True))
    env["NUMBA_CACHE_DIR"] = str(tmp)
    numba_config = sys.modules.get("numba.core.config")
    if numba_config is not None:  # numba already imported: its config read the old value
        numba_config.CACHE_DIR = str(tmp)
    _state["fallback"] = str(tmp)
    log.warning("pendabsorb: no writable numba cache (NUMBA_CACHE_DIR, the package's __pycache__, ~/.cache/numba); "
                "using the private temporary cache %s (%d files copied from the read-only caches)", tmp, seeded)
    return str(tmp)


__all__ = ["ensure_writable_cache"]
