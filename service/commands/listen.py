"""``mavkin listen [KEYEXPR]``: print what mavkin publishes on zenoh.

Readable lines by default (key, vehicle time, the payload's main values in
degrees or metres), or ``--json``: one object a line, ``{"key": ..., "value": ...}``.
Ctrl-C, ``--count`` or ``--duration`` ends it cleanly.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time

from mavkin.outlets.zenoh.options import ZenohOptions, open_session


def describe(key: str, value) -> str:
    """One readable line of a sample."""
    if not isinstance(value, dict):
        return f"{key} {value}"
    parts = [key]
    t = value.get("t")
    if isinstance(t, int | float):
        parts.append(f"t={t:.3f}")
    if all(isinstance(value.get(a), int | float) for a in ("roll", "pitch", "yaw")):
        parts.append(
            "roll {:.2f} pitch {:.2f} yaw {:.2f} deg".format(
                *(math.degrees(value[a]) for a in ("roll", "pitch", "yaw"))
            )
        )
    elif "roll_deg" in value and isinstance(value.get("roll_deg"), int | float):
        parts.append(
            f"roll {value['roll_deg']:.2f} pitch {value['pitch_deg']:.2f} yaw {value['yaw_deg']:.2f} deg"
        )
    elif "planar" in value and value.get("planar"):
        n, e = value["planar"][:2]
        parts.append(f"planar N {n:.1f} E {e:.1f} m")
    elif "lat" in value and isinstance(value.get("lat"), int | float):
        parts.append(f"lat {value['lat']:.7f} lon {value['lon']:.7f} alt {value['alt']:.1f} m")
    elif value.get("kind") == "alert":
        parts.append(f"{value.get('state')} {value.get('axis')} peak {value.get('peak_deg')} deg")
    elif value.get("kind") == "status":
        parts.append(
            f"link {value.get('link')} IMU {value.get('imu_source')} {value.get('imu_rate_hz')} Hz"
        )
    elif "kind" in value:
        parts.append(str(value["kind"]))
    return " ".join(parts)


def listen(
    opts: ZenohOptions,
    keyexpr: str | None = None,
    *,
    as_json: bool = False,
    count: int | None = None,
    duration: float | None = None,
    out=None,
) -> int:
    out = out or sys.stdout
    key = keyexpr or f"{opts.prefix}/**"
    done = threading.Event()
    lock = threading.Lock()
    seen = [0]

    def on_sample(sample) -> None:
        k = str(sample.key_expr)
        text = sample.payload.to_string()
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        line = json.dumps({"key": k, "value": value}) if as_json else describe(k, value)
        with lock:
            if done.is_set():
                return
            try:
                out.write(line + "\n")
                out.flush()
            except (BrokenPipeError, ValueError):  # `| head` closed the pipe
                done.set()
                return
            seen[0] += 1
            if count is not None and seen[0] >= count:
                done.set()

    session = open_session(opts)
    sub = session.declare_subscriber(key, on_sample)
    old = signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(f"listening on {key} (Ctrl-C to stop)", file=sys.stderr, flush=True)
    deadline = None if duration is None else time.monotonic() + duration
    try:
        while not done.wait(0.2):
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        done.set()
        signal.signal(signal.SIGINT, old)
        sub.undeclare()
        session.close()
    return 0
