"""dask.distributed maps: a 2-worker LocalCluster, resume, and a worker killed mid-run."""

import os
import signal
import threading

import numpy as np
import pytest

from pendabsorb.dynamics.sweeps import SweepOptions, settle
from pendabsorb.errors import ParameterError
from pendabsorb.model.presets import preset

distributed = pytest.importorskip("distributed")

from pendabsorb.service.distributed import read_map, run_map  # noqa: E402

# heavily damped so that each point settles in ~100 periods (a few ms): the tests are about
# the distribution, not the dynamics
P = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
OPTS = SweepOptions(settle_tol=1e-4, chunk_periods=10, min_periods=10)
W1 = P.Omega1
XV = W1 * np.linspace(0.9, 1.1, 6)
YV = np.array([0.002, 0.004, 0.006])


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=40) as cl, Client(cl) as client:
        yield cl, client


def test_local_cluster_of_two_workers_fills_the_grid(tmp_path):
    out = str(tmp_path / "map.csv")
    res = run_map(P, model="centered", x="Omega1", x_values=XV, y="F", y_values=YV, out=out, options=OPTS,
                  n_workers=2, chunk=4, progress=False)
    assert res.success and res.n_points == 18 and res.n_computed == 18
    cols, doc = read_map(out)
    assert doc["x"]["name"] == "Omega1" and doc["parameters"]["C1"] == P.C1
    assert sorted(zip(cols["i"].astype(int), cols["j"].astype(int))) == [(i, j) for i in range(6) for j in range(3)]
    # a point computed on a worker equals the same point computed here
    k = int(np.flatnonzero((cols["i"] == 2) & (cols["j"] == 1))[0])
    ref = settle(P.with_values(Omega1=float(XV[2]), F=float(YV[1])), model="centered", options=OPTS)
    assert cols["phi_amp"][k] == pytest.approx(ref["phi_amp"], rel=1e-12)
    assert cols["settled"].all()


def test_rerun_resumes_from_what_is_written(tmp_path, cluster):
    _, client = cluster
    out = str(tmp_path / "map.csv")
    run_map(P, model="centered", x="Omega1", x_values=XV, y="F", y_values=YV, out=out, options=OPTS, client=client,
            chunk=3, progress=False)
    with open(out, encoding="utf-8") as fh:
        lines = fh.readlines()
    with open(out, "w", encoding="utf-8") as fh:
        fh.writelines(lines[:8])  # header + 7 rows kept
        fh.write(lines[8][:10])  # and a torn line, as if killed mid-write
    res = run_map(P, model="centered", x="Omega1", x_values=XV, y="F", y_values=YV, out=out, options=OPTS,
                  client=client, chunk=3, progress=False)
    assert res.n_resumed == 7 and res.n_computed == 11 and res.success
    with pytest.raises(ParameterError):  # a different map into the same file
        run_map(P, model="centered", x="Omega1", x_values=XV[:3], y="F", y_values=YV, out=out, options=OPTS,
                client=client, progress=False)


def test_worker_killed_mid_run_loses_no_point(tmp_path, cluster):
    _, client = cluster
    out = str(tmp_path / "map.csv")
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed = threading.Event()

    def kill_once(rows):
        if not killed.is_set():
            killed.set()
            os.kill(victim, signal.SIGKILL)

    xv = W1 * np.linspace(0.9, 1.1, 12)
    res = run_map(P, model="centered", x="Omega1", x_values=xv, y="F", y_values=YV, out=out, options=OPTS,
                  client=client, chunk=2, progress=False, on_rows=kill_once)
    assert killed.is_set()
    assert victim not in client.run(os.getpid).values()  # the worker really died (its nanny restarts one)
    assert res.success and res.n_failed_tasks == 0
    cols, _ = read_map(out)
    pts = list(zip(cols["i"].astype(int), cols["j"].astype(int)))
    assert sorted(pts) == [(i, j) for i in range(12) for j in range(3)]  # every point, once
    assert np.all(np.isfinite(cols["phi_amp"]))


def test_bad_map_inputs(tmp_path):
    with pytest.raises(ParameterError):
        run_map(P, x="k1", x_values=[1.0], y="F", y_values=[0.1], out=str(tmp_path / "m.csv"))
    with pytest.raises(ParameterError):
        run_map(P, x="Omega1", x_values=[1.0], y="Omega1", y_values=[0.1], out=str(tmp_path / "m.csv"))
    with pytest.raises(ParameterError):
        run_map(P, x="Omega1", x_values=[1.0], y="F", y_values=[0.1], out=str(tmp_path / "m.npz"))
    with pytest.raises(ParameterError):
        run_map(P, x="Omega1", x_values=[1.0], y="F", y_values=[0.1], out=str(tmp_path / "m.csv"),
                scheduler="localhost:8786")


def test_cli_sweep_2d_map(tmp_path):
    from pendabsorb.cli import main

    out = tmp_path / "map.csv"
    rc = main(["sweep", "--preset", "primary", "--set", "c1_hat=20", "--set", "c2_hat=20", "--x", "Omega1",
               "--x-from", str(0.95 * W1), "--x-to", str(1.05 * W1), "--x-points", "3", "--y", "F", "--y-from",
               "0.002", "--y-to", "0.004", "--y-points", "2", "--settle-tol", "1e-4", "--no-progress",
               "--workers", "2", "--chunk", "2", "--out", str(out)])
    assert rc == 0
    cols, doc = read_map(str(out))
    assert len(cols["i"]) == 6 and doc["y"]["name"] == "F" and doc["model"] == "centered"
    assert main(["sweep", "--preset", "primary", "--x", "Omega1", "--x-from", "2", "--x-to", "3", "--y", "F",
                 "--y-from", "0", "--y-to", "1", "--out", str(tmp_path / "m.npz")]) == 2


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_one_line_naming_it_and_leaves_no_file(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "map.csv"
    addr = f"tcp://127.0.0.1:{_free_port()}"
    proc = subprocess.run([sys.executable, "-m", "pendabsorb.cli", "sweep", "--x", "Omega1", "--x-from", "2",
                           "--x-to", "3", "--x-points", "2", "--y", "F", "--y-from", "0.001", "--y-to", "0.002",
                           "--y-points", "2", "--scheduler", addr, "--no-progress", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip()
    assert err.startswith("pendabsorb: error: --scheduler") and addr in err and len(err.splitlines()) == 1, err
    assert not out.exists() and not (tmp_path / "map.csv.json").exists()
    with pytest.raises(ParameterError, match="--scheduler"):
        run_map(P, x="Omega1", x_values=XV[:2], y="F", y_values=YV[:1], out=str(out), scheduler=addr,
                connect_timeout_s=2)
