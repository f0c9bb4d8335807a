"""Fuzzing through the real paths: hostile bytes into a live ``mavkin run`` over UDP and
TCP, and into ``mavkin analyze`` as a replayed log.

The cases are ``mavkin.sim.hostile``'s (seeded; bit flips, truncation, length lies,
MAVLink 1/2, bad signatures, junk, over-long and short payloads, unknown ids and
flags). For the live paths the expected counts come from a bare framer run over the
same bytes here: mavkin must frame exactly as many good frames and count exactly as
many bad ones by cause (bad CRC, unknown id, bad header, junk bytes, long payloads),
answer ``/api/health`` within 1 s throughout and still be running at the end. The
replay must end with exit 0 and find at least every frame that is valid on its own.

The rate baseline is pymavlink's ``parse_buffer`` over the same bytes in this run.

    .venv/bin/python bench/fuzz.py              # 1,000,000 cases
    MAVKIN_FUZZ_CASES=100000 .venv/bin/python bench/fuzz.py
"""

from __future__ import annotations

import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.mavlink.framing import Framer  # noqa: E402
from mavkin.sim.hostile import fuzz_cases, v2_frame  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from bench._live import free_port  # noqa: E402
from bench._timing import record  # noqa: E402

N = int(os.environ.get("MAVKIN_FUZZ_CASES", 1_000_000))
SEED = 1
COMPARED = ("frames", "bad_crc", "unknown_msgid", "bad_header", "junk_bytes", "long_payload")
# Appended to every stream: zeros past any pending candidate's span, then a good frame,
# so that a live framer (never flushed) has judged every bad candidate.
TAIL = bytes(300) + v2_frame(0, bytes((2, 3, 81, 4, 0, 0, 0, 4, 3)), sysid=250, seq=1)


def _health(port: int, timeout: float = 2.0) -> tuple[dict, float]:
    t0 = time.perf_counter()
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=timeout) as r:
        h = json.loads(r.read())
    return h, time.perf_counter() - t0


def _expected(data: bytes) -> dict:
    fr = Framer()
    fr.feed(data)
    return {k: v for k, v in fr.stats.as_dict().items() if k in COMPARED}


def _start(link: str, http: int) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "run", link, "--http", f"127.0.0.1:{http}",
         "--status-every", "0", "--no-zenoh"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while True:
        try:
            _health(http)
            return proc
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                err = proc.stderr.read().decode() if proc.poll() is not None else "timeout"
                raise RuntimeError(f"mavkin run did not start: {err}") from None
            time.sleep(0.1)


def _finish(proc, http: int, total: int, worst: float) -> dict:
    deadline = time.monotonic() + 120
    while True:
        h, dt = _health(http)
        worst = max(worst, dt)
        if h["ingest"]["framing"]["bytes_in"] >= total or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    alive = proc.poll() is None
    proc.terminate()
    proc.wait(10)
    got = {k: v for k, v in h["ingest"]["framing"].items() if k in COMPARED}
    return {"alive": alive, "framing": got, "bytes_in": h["ingest"]["framing"]["bytes_in"],
            "health_worst_s": worst, "dropped": h["ingest"].get("queue", {}).get("dropped")}  # fmt: skip


def run_udp(datagrams: list[bytes]) -> dict:
    udp, http = free_port(socket.SOCK_DGRAM), free_port()
    proc = _start(f"udpin:127.0.0.1:{udp}", http)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    worst = 0.0
    t0 = time.perf_counter()
    for i, d in enumerate(datagrams):
        sock.sendto(d, ("127.0.0.1", udp))
        sent += len(d)
        if i % 500 == 499:
            # keep within 256 kB of what mavkin has read: the kernel would drop the rest
            while True:
                h, dt = _health(http)
                worst = max(worst, dt)
                if sent - h["ingest"]["framing"]["bytes_in"] < 256_000:
                    break
                time.sleep(0.002)
    out = _finish(proc, http, sent, worst)
    out["wall_s"] = time.perf_counter() - t0
    sock.close()
    return out


def run_tcp(data: bytes) -> dict:
    port, http = free_port(), free_port()
    proc = _start(f"tcpin:127.0.0.1:{port}", http)
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    t0 = time.perf_counter()
    worst = 0.0
    step = 1 << 16
    for i in range(0, len(data), step):
        sock.sendall(data[i : i + step])  # blocks when mavkin reads slower: TCP's own pacing
        if (i // step) % 64 == 63:
            worst = max(worst, _health(http)[1])
    out = _finish(proc, http, len(data), worst)
    out["wall_s"] = time.perf_counter() - t0
    sock.close()
    return out


def run_replay(cases, valid_alone: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "fuzz.tlog")
        t_us = 1_700_000_000_000_000
        with open(path, "wb") as f:
            for c in cases:
                t_us += 1000
                f.write(t_us.to_bytes(8, "big") + c.data)
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-m", "mavkin", "analyze", "--json", "--no-progress", path],
            capture_output=True, text=True,
        )  # fmt: skip
        wall = time.perf_counter() - t0
    out = {"exit": r.returncode, "wall_s": wall}
    if r.returncode == 0:
        rep = json.loads(r.stdout)
        out["frames"] = rep["framing"]["frames"]
        out["ok"] = rep["framing"]["frames"] >= valid_alone
    else:
        out["stderr"] = r.stderr[-2000:]
    return out


def main() -> int:
    print(f"{N:,} cases, seed {SEED}, {os.cpu_count()} cores")
    t0 = time.perf_counter()
    cases = list(fuzz_cases(SEED, N))
    data = b"".join(c.data for c in cases) + TAIL
    print(f"generated {len(data) / 1e6:.1f} MB in {time.perf_counter() - t0:.1f} s")

    valid_alone = 0
    for c in cases:
        fr = Framer()
        valid_alone += len(fr.feed(c.data) + fr.flush())
    expected = _expected(data)

    t0 = time.perf_counter()
    ref = mavlink.MAVLink(None)
    ref.robust_parsing = True
    for i in range(0, len(data), 1 << 16):
        ref.parse_buffer(data[i : i + (1 << 16)])
    base_s = time.perf_counter() - t0
    print(f"baseline: pymavlink parse_buffer {N / base_s:,.0f} cases/s")

    datagrams, cur = [], b""
    for c in cases:  # datagrams of whole cases, up to a radio's 1,400 bytes
        if cur and len(cur) + len(c.data) > 1400:
            datagrams.append(cur)
            cur = b""
        cur += c.data
    datagrams += [cur, TAIL]

    failures = 0
    for name, result in (("udp", run_udp(datagrams)), ("tcp", run_tcp(data))):
        same = result["framing"] == expected
        ok = result["alive"] and same and result["health_worst_s"] < 1.0
        failures += not ok
        print(
            f"{name}: {'ok' if ok else 'FAILED'}; {N / result['wall_s']:,.0f} cases/s "
            f"({N / result['wall_s'] / (N / base_s):.2f}x pymavlink's parse); "
            f"alive {result['alive']}; counts {'identical' if same else 'DIFFER'}; "
            f"health worst {result['health_worst_s'] * 1000:.0f} ms; "
            f"hand-over drops {result['dropped']}"
        )
        if not same:
            print(f"  expected {expected}\n  got      {result['framing']}")
        record(f"fuzz through a live run over {name}", N / result["wall_s"], "cases/s",
               ratio=base_s / result["wall_s"], baseline="pymavlink parse_buffer")  # fmt: skip
    rep = run_replay(cases, valid_alone)
    ok = rep["exit"] == 0 and rep.get("ok", False)
    failures += not ok
    print(
        f"replay: {'ok' if ok else 'FAILED'}; {N / rep['wall_s']:,.0f} cases/s "
        f"({N / rep['wall_s'] / (N / base_s):.2f}x); exit {rep['exit']}; "
        f"frames {rep.get('frames')} (>= {valid_alone} valid alone)"
    )
    if "stderr" in rep:
        print(rep["stderr"])
    record("fuzz replayed through analyze", N / rep["wall_s"], "cases/s",
           ratio=base_s / rep["wall_s"], baseline="pymavlink parse_buffer")  # fmt: skip
    print(f"expected: {expected}")
    magic_cost()
    return 1 if failures else 0


def magic_cost(reps: int = 2000) -> float:
    """What a datagram of magic bytes (1,400 of 0xFD: every byte a candidate) costs the
    framer against 1,400 random bytes, in this run; the resync's goal is a few times at
    most (a per-candidate scan in Python made it 29x)."""
    magic, noise = b"\xfd" * 1400, random.Random(SEED).randbytes(1400)

    def cost(data: bytes) -> float:
        t0 = time.perf_counter()
        for _ in range(reps):
            f = Framer()
            f.feed(data)
            f.flush()
        return (time.perf_counter() - t0) / reps

    c_noise = min(cost(noise) for _ in range(3))
    worst = 0.0
    for name, flood in (("0xFD", magic), ("0xFE", b"\xfe" * 1400)):
        c_magic = min(cost(flood) for _ in range(3))
        print(f"resync: a {name} datagram {c_magic * 1e6:.0f} us, random bytes "
              f"{c_noise * 1e6:.0f} us ({c_magic / c_noise:.1f}x)")  # fmt: skip
        record(f"resync: a datagram of {name} against random bytes", c_magic * 1e6, "us",
               ratio=c_noise / c_magic, baseline="1,400 random bytes", goal="cost <= a few x")  # fmt: skip
        worst = max(worst, c_magic / c_noise)
    return worst


if __name__ == "__main__":
    sys.exit(main())
