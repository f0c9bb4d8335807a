"""``mavkin analyze --dask`` on a real Dask LocalCluster of 2 worker processes on loopback:
the same results as ``--jobs 1``, with the workers reading the paths or getting the bytes."""

import json
import subprocess
import sys

import pytest

from .conftest import require, write_sim_tlog
from .live import ROOT


def _analyze(*args):
    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "analyze", *args, "--json", "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for log in out["logs"]:
        log.pop("timing", None)
    out["summary"].pop("wall_s")
    return out


@pytest.fixture(scope="module")
def cluster():
    distributed = require("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=40,
    ) as c:  # fmt: skip
        yield c.scheduler_address


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    a = write_sim_tlog(d / "a.tlog", 30.0, scenario="square", seed=4)
    b = write_sim_tlog(d / "b.tlog", 30.0, scenario="fixed-wing", seed=5)
    missing = str(d / "gone.tlog")
    return [a, b, missing]


def test_dask_gives_the_same_results_as_one_local_process(cluster, logs):
    local = _analyze(*logs, "--jobs", "1")
    remote = _analyze(*logs, "--dask", cluster)
    assert remote == local
    assert local["summary"]["logs"] == 3 and local["summary"]["failed"] == 1
    assert "log file not found" in local["logs"][2]["error"]


def test_dask_send_ships_the_bytes_to_the_workers(cluster, logs):
    local = _analyze(*logs[:2], "--jobs", "1")
    shipped = _analyze(*logs[:2], "--dask", cluster, "--dask-send")
    assert shipped == local


def test_an_unreachable_scheduler_is_a_clear_error(logs):
    from .live import free_port

    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "analyze", logs[0], "--dask", f"tcp://127.0.0.1:{free_port()}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2 and "cannot reach the Dask scheduler" in res.stderr
    assert "Traceback" not in res.stderr
