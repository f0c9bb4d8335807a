"""What is not a log is refused, by ``mavkin run`` and ``mavkin analyze`` alike: a missing
file, a FIFO, a dangling link, a folder, text, HTML, random bytes and an empty file, each
one line and exit 2."""

import os

from .live import mavkin


def test_unreadable_and_empty_inputs(tmp_path):
    res = mavkin("analyze", str(tmp_path / "missing.tlog"))
    assert res.returncode == 2 and "missing.tlog" in res.stderr and "Traceback" not in res.stderr
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(os.urandom(5000))
    res = mavkin("analyze", str(junk), "--json")  # no frame in it: not a log, whatever its name
    assert res.returncode == 2 and "not a log" in res.stderr and res.stdout == ""


def test_a_fifo_a_dangling_link_and_a_folder_are_refused_by_name(tmp_path):
    """A FIFO named like a log would block the replay for ever: each non-regular file is
    a one-line error that says what it is, exit 2, from run and from analyze (which reads
    a folder's logs instead)."""
    fifo = tmp_path / "live.tlog"
    os.mkfifo(fifo)
    link = tmp_path / "gone.bin"
    link.symlink_to(tmp_path / "nowhere.bin")
    folder = tmp_path / "logs.tlog"
    folder.mkdir()
    for path, words in ((fifo, "is a FIFO"), (link, "which does not exist"), (folder, "a folder")):
        res = mavkin("run", str(path), "--status-every", "0", "--no-zenoh")
        assert res.returncode == 2 and words in res.stderr, res.stderr
        assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    for path, words in ((fifo, "is a FIFO"), (link, "which does not exist")):
        res = mavkin("analyze", str(path))
        assert res.returncode == 2 and words in res.stderr, res.stderr
        assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_only_logs_are_logs(tmp_path):
    """A file is a log by its bytes, whatever its name: text, HTML, random bytes and an
    empty file are each one line and exit 2, from run and from analyze."""
    import numpy as np

    files = {
        "README.md": b"# mavkin\n\nA MAVLink ground station.\n" * 50,
        "report.html": b"<!doctype html><html><body><p>0 messages</p></body></html>\n" * 20,
        "noise.tlog": np.random.default_rng(7).bytes(300_000),
        "empty.bin": b"",
    }
    for name, data in files.items():
        path = tmp_path / name
        path.write_bytes(data)
        for cmd in (["run", str(path), "--no-zenoh", "--status-every", "0"],
                    ["analyze", str(path), "--no-progress"]):  # fmt: skip
            res = mavkin(*cmd)
            lines = res.stderr.strip().splitlines()
            assert res.returncode == 2 and len(lines) == 1, (cmd, res.stderr)
            assert "not a log" in lines[0] and "Traceback" not in res.stderr
