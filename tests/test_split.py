"""``analyze`` with the log read and ingested in a second process (mavkin.split) against
everything in one process: the same report to the bit, for every kind of log, and a
child that fails or dies is an error with its reason, never a hang."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import pickle
import threading

import pytest
from mavkin import events as ev
from mavkin.commands.analyze import analyze
from mavkin.sim.faults import Fault
from mavkin.sources import SourceError
from mavkin.split import _TYPES, IngestionProcessError, decode, encode, run_split
from mavkin.vehicle.pipeline import PipelineSettings
from mavkin.vehicle.series import series_rows

from .conftest import shared_log, write_sim_tlog
from .logwriters import write_ulog

pytestmark = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: no second process")


def _report(r: dict) -> dict:
    return {k: v for k, v in r.items() if k not in ("timing", "_pipelines")}


@pytest.fixture(scope="module")
def faulty_log(tmp_path_factory):
    """A reboot, two faults, and damage: junk between records and a record cut short."""
    d = tmp_path_factory.mktemp("split")
    path = write_sim_tlog(
        d / "faults.tlog", 90.0, scenario="square", seed=5, reboot_at=60.0,
        faults=(Fault("vibration", 20.0, 10.0), Fault("compass", 35.0, 15.0)),
    )  # fmt: skip
    data = bytearray(open(path, "rb").read())
    third = len(data) // 3
    data[third : third + 40] = os.urandom(40)  # a stretch of noise mid-log
    data[2 * third : 2 * third + 3] = b"\xfd\xff\xff"  # a frame claiming too much
    with open(path, "wb") as f:
        f.write(data)
    return path


@pytest.mark.parametrize(
    "log", ["faults", "copter_real_cmac_dronekit_flight.tlog", "ulog"],
)  # fmt: skip
def test_two_processes_give_the_same_report_as_one(log, faulty_log, tmp_path):
    if log == "faults":
        path = faulty_log
    elif log == "ulog":
        path = write_ulog(tmp_path / "f.ulg", seconds=40.0)
    else:
        path = shared_log(log)
    one = analyze(path, progress=False, jobs=1)
    two = analyze(path, progress=False, jobs=2)
    assert (one["timing"]["processes"], two["timing"]["processes"]) == (1, 2)
    assert two["timing"]["ingest_peak_rss_mb"] > 10  # read off the child's /proc
    assert _report(two) == _report(one)
    if log == "faults":  # the damage crossed the pipe too
        assert one["framing"]["junk_bytes"] > 0
        assert one["vehicles"][0]["reboots"] == 1


def test_the_series_and_the_pipelines_are_this_process_own(faulty_log):
    one = analyze(faulty_log, progress=False, jobs=1, keep_pipelines=True)
    two = analyze(faulty_log, progress=False, jobs=2, keep_pipelines=True)
    (p1,), (p2,) = one["_pipelines"].values(), two["_pipelines"].values()
    rows1, rows2 = list(series_rows(p1.series)), list(series_rows(p2.series))
    assert len(rows1) > 4000
    assert rows2 == rows1
    # the link report reads the child's ingestor, handed back at the end
    assert p2.status_update().status["link_stats"]["received"] > 20000


def test_with_another_thread_running_the_child_starts_afresh_and_agrees(faulty_log):
    # a fork beside a running thread could copy a lock it holds: the child is spawned
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        two = analyze(faulty_log, progress=False, jobs=2)
    finally:
        stop.set()
        t.join()
    assert two["timing"]["processes"] == 2
    assert _report(two) == _report(analyze(faulty_log, progress=False, jobs=1))


def test_progress_comes_from_the_child_and_reaches_the_end(faulty_log):
    from mavkin.session import Session

    seen = []
    s = PipelineSettings()
    s.batch = True
    run_split(faulty_log, Session(s).hub, progress=lambda done, total: seen.append((done, total)))
    size = os.path.getsize(faulty_log)
    assert len(seen) > 5  # a batch of events a report
    assert all(t == size for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1][0] == size


def test_an_unreadable_log_is_a_source_error_from_the_child(tmp_path):
    from mavkin.session import Session

    with pytest.raises(SourceError, match="nothing.tlog"):
        run_split(str(tmp_path / "nothing.tlog"), Session().hub)
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a ulog at all" * 10)
    with pytest.raises(SourceError):
        run_split(str(bad), Session().hub)
    assert not multiprocessing.active_children()


def test_a_child_that_dies_is_an_error_not_a_hang(faulty_log):
    from mavkin.session import Session

    def kill(done, total):
        for child in multiprocessing.active_children():
            if child.name == "mavkin-ingest":
                child.kill()

    with pytest.raises(IngestionProcessError, match="ingestion process ended"):
        run_split(faulty_log, Session().hub, progress=kill)
    assert not multiprocessing.active_children()


def _example(cls, k: int):
    """An instance of an event type, a value of each field's annotated type."""
    values = []
    for f in dataclasses.fields(cls):
        a = str(f.type)
        if a.startswith("tuple"):
            v = (0.5 + k, -1.25, 3.0) if "None" not in a or k % 2 else None
        elif a.startswith("int"):
            v = 7 + k
        elif a.startswith("float"):
            v = 0.1 * k + 0.03
        elif a.startswith("str"):
            v = f"text {k}"
        elif a.startswith("bool"):
            v = bool(k % 2)
        else:
            v = {"k": k} if a.startswith("dict") else None
        values.append(v)
    return cls(*values)


def test_every_event_type_crosses_the_pipe_whole():
    made = [_example(cls, k) for k in range(3) for cls in _TYPES]
    back = decode(pickle.loads(pickle.dumps(encode(made))))
    assert back == made
    assert [type(b) for b in back] == [type(m) for m in made]
    assert len(_TYPES) == len({type(m) for m in made}) >= 16  # ImuSample ... SensorHealth
    assert math.isnan(decode(encode([ev.Event(1, 1, math.nan, 0.0)]))[0].t)


def test_the_cli_uses_two_processes_by_default_and_one_with_jobs_1(square_log):
    import json
    import subprocess
    import sys

    def run(*extra):
        r = subprocess.run(
            [sys.executable, "-m", "mavkin", "analyze", "--json", "--no-progress", square_log,
             *extra], capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    default, one = run(), run("--jobs", "1")
    assert (default["timing"]["processes"], one["timing"]["processes"]) == (2, 1)
    assert _report(default) == _report(one)


def test_a_bounded_counter_keeps_its_counts_limit_and_overflow_across_processes():
    from mavkin.counting import OTHER, BoundedCounter

    c = BoundedCounter(limit=2)
    for key in (31, 33, 31, 40, 41):
        c.add(key)
    back = pickle.loads(pickle.dumps(c))
    assert dict(back) == {31: 2, 33: 1, OTHER: 2} == dict(c)
    assert (back.limit, back.overflow_keys) == (2, 2)
    back.add(50)  # still bounded after the crossing
    assert back[OTHER] == 3 and len(back) == 3


def _long_log(square_log, tmp_path) -> str:
    """A path of its own, to find the processes by; the flight five times over (its clock
    going back each time, as reboots), so that it is still being read a second later."""
    log = str(tmp_path / "long.tlog")
    with open(square_log, "rb") as f:
        data = f.read()
    with open(log, "wb") as f:
        f.write(data * 5)
    return log


def _processes_of(log: str) -> list[int]:
    """The pids whose command line names ``log`` (the analysis and its forked child)."""
    pids = []
    for pid in os.listdir("/proc"):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if log.encode() in f.read():
                    pids.append(int(pid))
        except OSError:
            pass
    return pids


def _analysis_with_its_child(log: str):
    import signal
    import subprocess
    import sys

    p = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "analyze", "--no-progress", log],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    for _ in range(200):  # bounded: the second process appears within a second or two
        if len(_processes_of(log)) >= 2 or p.poll() is not None:
            break
        threading.Event().wait(0.05)
    pids = _processes_of(log)
    assert len(pids) >= 2, "the child never started"
    return p, [pid for pid in pids if pid != p.pid]


def test_an_interrupted_analysis_exits_130_and_leaves_no_process(square_log, tmp_path):
    import signal

    log = _long_log(square_log, tmp_path)
    p, _ = _analysis_with_its_child(log)
    p.send_signal(signal.SIGINT)  # ^C to the analysis only
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err
    assert _processes_of(log) == []


def test_a_killed_ingestion_process_is_a_clear_error(square_log, tmp_path):
    import signal

    log = _long_log(square_log, tmp_path)
    p, children = _analysis_with_its_child(log)
    for pid in children:
        os.kill(pid, signal.SIGKILL)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1 and out == ""
    assert "mavkin: the ingestion process ended" in err and "--jobs 1" in err
    assert "Traceback" not in err
