"""2-D maps of settled responses computed on dask.distributed (not part of the numeric core).

Each point of an ``x_values x y_values`` grid of two parameters (e.g. ``Omega1 x F``,
``eps x Omega1``, ``a x Omega``) is settled independently from the parameters' initial state
(:func:`pendabsorb.dynamics.sweeps.settle`: until the stroboscopic map converges), so points are
embarrassingly parallel.  Points are batched into tasks of ``chunk`` points (a task of a few
hundred milliseconds keeps the scheduler's per-task overhead, ~1 ms, negligible).

Output: **one CSV file** (``out``), one row per point, columns ``i, j, <x>, <y>, phi_amp, u_amp,
phi_rms, u_rms, phi_mean, u_mean, a1, a2, settled, response_periods, periods``, appended and
flushed as each task completes; plus a JSON sidecar ``<out>.json`` with the parameters, model,
grid, options and column descriptions (the parameters that made the file).  Rows arrive in
completion order (sort by ``i, j``).  A rerun with the same sidecar resumes: points already in
the CSV are skipped.  A worker lost mid-run costs no point: the scheduler re-runs its tasks on
the other workers (a nanny restarts the lost one), and tasks that raise are retried.

This module imports dask.distributed; the numeric core never imports it.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..dynamics.orbits import VARY, params_with
from ..dynamics.sweeps import SweepOptions, settle
from ..errors import ParameterError
from ..model.parameters import Parameters, _check_model, export_dict, load_parameters

__all__ = ["MAP_COLUMNS", "MapResult", "run_map", "read_map", "sidecar_path"]

STAT_COLUMNS = ("phi_amp", "u_amp", "phi_rms", "u_rms", "phi_mean", "u_mean", "a1", "a2", "settled",
                "response_periods", "periods")
MAP_COLUMNS = ("i", "j")  # then the two parameter names, then STAT_COLUMNS
FORMAT = "pendabsorb-map"


def sidecar_path(out: str) -> str:
    return out + ".json"


def _compute_chunk(params_block: dict, model: str, xname: str, yname: str, pts: list, opts: dict) -> list:
    """Worker side: settle every ``(i, j, x, y)`` of ``pts``; returns rows (lists of floats)."""
    base, _ = load_parameters({"parameters": params_block})
    so = SweepOptions(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in opts.items()})
    rows = []
    for i, j, xv, yv in pts:
        try:
            P = params_with(base, xname, xv, {yname: yv})
            r = settle(P, model=model, options=so)
            stats = [float(r.get(k, math.nan)) for k in STAT_COLUMNS]
        except ParameterError:
            stats = [math.nan] * len(STAT_COLUMNS)
        rows.append([i, j, xv, yv] + stats)
    return rows


@dataclass(frozen=True)
class MapResult:
    """A finished (or resumed) map: the file, counts and what made it."""

    out: str
    sidecar: str
    x: str
    y: str
    n_points: int
    n_computed: int
    n_resumed: int
    n_tasks: int
    n_failed_tasks: int
    elapsed_s: float
    status: str
    message: str

    @property
    def success(self) -> bool:
        return self.status == "done"


def _check_grid(name: str, values) -> np.ndarray:
    if name not in VARY:
        raise ParameterError("--x/--y", name, "one of " + ", ".join(VARY))
    v = np.asarray(values, dtype=float).ravel()
    if v.size < 1 or not np.all(np.isfinite(v)):
        raise ParameterError(name, values, "one or more finite values")
    return v


def _sidecar_doc(params, model, x, xv, y, yv, opts: SweepOptions) -> dict:
    return {"format": FORMAT, "version": 1, "model": model, "parameters": export_dict(params, model)["parameters"],
            "x": {"name": x, "values": xv.tolist()}, "y": {"name": y, "values": yv.tolist()},
            "options": asdict(opts),
            "columns": list(MAP_COLUMNS) + [x, y] + list(STAT_COLUMNS),
            "description": "one row per grid point (i indexes x, j indexes y), in completion order; amplitudes are "
                           "half peak-to-peak (rad, m) after the stroboscopic map converged (settled = 1), rms of "
                           "the fluctuation, a1/a2 the scaled harmonic amplitudes"}


def _done_points(out: str, ncols: int) -> set:
    done = set()
    if not os.path.exists(out):
        return done
    with open(out, encoding="utf-8", newline="") as fh:
        rd = csv.reader(fh)
        next(rd, None)
        for row in rd:
            if len(row) == ncols:  # a torn last line (killed mid-write) is recomputed
                try:
                    done.add((int(float(row[0])), int(float(row[1]))))
                except ValueError:
                    continue
    return done


def _progress_bar(done: int, total: int, t0: float, stream=None) -> None:
    stream = stream or sys.stderr
    width = 30
    frac = done / total if total else 1.0
    bar = "#" * int(round(frac * width))
    el = time.monotonic() - t0
    eta = el / frac - el if frac > 0 else float("nan")
    stream.write(f"\r[{bar:<{width}}] {done}/{total} points  {el:6.1f} s  eta {eta:6.1f} s")
    if done >= total:
        stream.write("\n")
    stream.flush()


def run_map(params: Parameters, *, model: str = "centered", x: str, x_values, y: str, y_values, out: str,
            options: SweepOptions | None = None, scheduler: str | None = None, client=None, n_workers: int = 2,
            chunk: int = 10, retries: int = 3, progress: bool | callable = True, on_rows=None,
            connect_timeout_s: float = 10.0) -> MapResult:
    """Compute the settled response on the grid ``x_values x y_values`` with dask.distributed.

    Parameters
    ----------
    params : Parameters
        Base parameters; ``x`` and ``y`` (names of :data:`pendabsorb.dynamics.orbits.VARY`) are replaced
        at each point.
    out : str
        CSV path (``.csv``); the sidecar is ``out + ".json"``.  If both exist and the sidecar
        describes the same map, the run resumes; a different map raises.
    options : SweepOptions
        Settling options of every point.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running scheduler; default a ``LocalCluster`` of
        ``n_workers`` single-threaded worker processes, closed at the end.
    client : distributed.Client, optional
        An existing client (takes precedence over ``scheduler``).
    chunk : int
        Points per task.
    retries : int
        Retries of a task that raises (worker loss is handled by the scheduler itself).
    progress : bool or callable
        A text progress bar on stderr, or ``progress(done, total)``.
    on_rows : callable, optional
        ``on_rows(rows)`` after each task is written (tests use it to kill a worker mid-run).
    connect_timeout_s : float
        How long ``scheduler`` may take to answer; an unreachable one raises :class:`ParameterError`
        naming ``--scheduler`` (before: a 30 s wait and a 56-line traceback).

    Returns
    -------
    MapResult
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    opts = options or SweepOptions()
    xv, yv = _check_grid(x, x_values), _check_grid(y, y_values)
    if x == y:
        raise ParameterError("--y", y, f"a parameter other than --x = {x}")
    if not isinstance(out, str) or not out.endswith(".csv"):
        raise ParameterError("--out", out, "a path ending in .csv")
    for name, v, lo, hi in (("chunk", chunk, 1, 100_000), ("n_workers", n_workers, 1, 1024),
                            ("retries", retries, 0, 100)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
            raise ParameterError(name, v, f"an integer in [{lo}, {hi}]")
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.startswith(("tcp://", "tls://",
                                                                                          "inproc://"))):
        raise ParameterError("--scheduler", scheduler, "an address tcp://HOST:PORT")
    # validate every point up front: a bad corner of the grid is a usage error, not NaN rows
    for xx in (xv.min(), xv.max()):
        for yy in (yv.min(), yv.max()):
            params_with(params, x, float(xx), {y: float(yy)})
    if isinstance(connect_timeout_s, bool) or not (isinstance(connect_timeout_s, (int, float))
                                                   and 0 < connect_timeout_s <= 600):
        raise ParameterError("connect_timeout_s", connect_timeout_s, "a number of seconds in (0, 600]")
    return _run_map_impl(params, model, x, xv, y, yv, out, opts, scheduler, client, n_workers, chunk, retries,
                         progress, on_rows, connect_timeout_s)


def _connect(scheduler: str, timeout_s: float):
    """A client of the scheduler at ``scheduler``, or :class:`ParameterError` naming ``--scheduler``."""
    import socket
    from urllib.parse import urlsplit

    from distributed import Client

    u = urlsplit(scheduler)
    if u.scheme in ("tcp", "tls") and u.hostname:
        # a refused or unroutable address answers at once here; Client would retry until its timeout
        try:
            socket.create_connection((u.hostname, u.port or 8786), timeout=timeout_s).close()
        except (OSError, ValueError) as exc:
            raise ParameterError("--scheduler", scheduler, "the address of a running Dask scheduler",
                                 f"cannot connect: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        return Client(scheduler, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:  # distributed raises OSError("Timed out trying to connect")
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ParameterError("--scheduler", scheduler, "the address of a running Dask scheduler",
                             f"no answer within {timeout_s:g} s: {why[:200]}") from None


def _run_map_impl(params, model, x, xv, y, yv, out, opts, scheduler, client, n_workers, chunk, retries, progress,
                  on_rows, connect_timeout_s=10.0) -> MapResult:
    t0 = time.monotonic()
    if client is None and scheduler is not None:
        # connect before any file is written: an unreachable scheduler leaves nothing behind
        client = _connect(scheduler, connect_timeout_s)
        own_client = True
    else:
        own_client = False
    try:
        return _run_map_files(params, model, x, xv, y, yv, out, opts, client, own_client, n_workers, chunk, retries,
                              progress, on_rows, t0)
    except BaseException:
        if own_client:
            client.close()
        raise


def _run_map_files(params, model, x, xv, y, yv, out, opts, client, own_client, n_workers, chunk, retries, progress,
                   on_rows, t0) -> MapResult:
    from distributed import Client, LocalCluster, as_completed

    side = sidecar_path(out)
    doc = _sidecar_doc(params, model, x, xv, y, yv, opts)
    columns = doc["columns"]
    resumed = set()
    if os.path.exists(out):
        old = None
        if os.path.exists(side):
            with open(side, encoding="utf-8") as fh:
                try:
                    old = json.load(fh)
                except json.JSONDecodeError:
                    old = None
        if old != json.loads(json.dumps(doc)):
            raise ParameterError("--out", out, "a new file, or the file of the same map to resume",
                                 f"{out} exists but {side} describes a different map (or is missing)")
        resumed = _done_points(out, len(columns))
    else:
        with open(side, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=1)
        with open(out, "w", encoding="utf-8", newline="") as fh:
            fh.write(",".join(columns) + "\n")
    todo = [(i, j, float(xv[i]), float(yv[j])) for i in range(len(xv)) for j in range(len(yv))
            if (i, j) not in resumed]
    total = len(xv) * len(yv)
    tasks = [todo[k:k + chunk] for k in range(0, len(todo), chunk)]
    block = params.as_dict()
    od = asdict(opts)
    cluster = None
    n_failed = 0
    done = len(resumed)
    report = progress if callable(progress) else (
        (lambda d, t: _progress_bar(d, t, t0)) if progress else None)
    try:
        if client is None:
            # dashboard on a random free port: None does not disable it (dask/distributed#8136)
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=40)
            client = Client(cluster)
            own_client = True
        futures = [client.submit(_compute_chunk, block, model, x, y, pts, od, retries=retries, pure=False)
                   for pts in tasks]
        if report and tasks:
            report(done, total)
        with open(out, "a", encoding="utf-8", newline="") as fh:
            for fut in as_completed(futures):
                try:
                    rows = fut.result()
                except Exception:  # noqa: BLE001 - a task that failed all its retries: its points stay missing
                    n_failed += 1
                    continue
                for r in rows:
                    fh.write(",".join(repr(int(v)) if k < 2 else f"{v:.17g}" for k, v in enumerate(r)) + "\n")
                fh.flush()
                done += len(rows)
                if report:
                    report(done, total)
                if on_rows is not None:
                    on_rows(rows)
    finally:
        if own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    computed = done - len(resumed)
    status = "done" if done == total else "incomplete"
    msg = (f"{done}/{total} points in {out} ({computed} computed, {len(resumed)} resumed) in "
           f"{time.monotonic() - t0:.1f} s" + (f"; {n_failed} tasks failed after {retries} retries (rerun to "
                                                  "resume)" if n_failed else ""))
    return MapResult(out=out, sidecar=side, x=x, y=y, n_points=total, n_computed=computed, n_resumed=len(resumed),
                     n_tasks=len(tasks), n_failed_tasks=n_failed, elapsed_s=time.monotonic() - t0, status=status,
                     message=msg)


def read_map(out: str) -> tuple[dict, dict]:
    """Read a map: ``(columns as arrays sorted by (i, j), sidecar dict)``."""
    with open(sidecar_path(out), encoding="utf-8") as fh:
        doc = json.load(fh)
    data = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    if data.size:
        order = np.lexsort((data[:, 1], data[:, 0]))
        data = data[order]
    cols = {name: data[:, k] if data.size else np.empty(0) for k, name in enumerate(doc["columns"])}
    return cols, doc
