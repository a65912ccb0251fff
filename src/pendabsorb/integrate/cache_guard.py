"""Drop numba's on-disk cache of kernels whose inlined code changed in another file (docs/engine.md)."""

from __future__ import annotations

import hashlib
import os


def guard_numba_cache(dispatchers, dependencies, stamp_name: str) -> bool:
    """Drop the on-disk numba cache of ``dispatchers`` when a dependency's source changed.

    numba stamps a cached function with its *own* file only ("cache invalidation fails to
    recognize changes in symbols defined in a different file", numba's caching notes; numba
    issue 8851, PR 8396 still open): a kernel that
    inlines ``models.rhs`` keeps running the old right-hand side after ``models.py`` changes
    (say, a new variational system) until its own file is touched.  This keeps a hash of the
    ``dependencies`` beside the cache (file ``stamp_name``) and flushes the dispatchers'
    cache indexes when it moves, so the next call recompiles.

    Parameters
    ----------
    dispatchers : sequence of numba dispatchers
        ``@njit(cache=True)`` functions sharing one cache directory.
    dependencies : sequence of str
        Source files whose code those functions inline.
    stamp_name : str
        File name of the stamp inside the cache directory.

    Returns
    -------
    bool
        True when the cache was flushed.
    """
    try:
        h = hashlib.sha256()
        for path in dependencies:
            with open(path, "rb") as fh:
                h.update(fh.read())
        stamp = h.hexdigest()
        cache_dir = dispatchers[0]._cache.cache_path
        stamp_file = os.path.join(cache_dir, stamp_name)
        old = None
        if os.path.exists(stamp_file):
            with open(stamp_file, encoding="ascii") as fh:
                old = fh.read().strip()
        if old == stamp:
            return False
        for d in dispatchers:
            d._cache.flush()
        os.makedirs(cache_dir, exist_ok=True)
        tmp = f"{stamp_file}.{os.getpid()}"
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(stamp)
        os.replace(tmp, stamp_file)
        return True
    except Exception:  # pragma: no cover - read-only tree: numba then compiles in memory anyway
        return False

