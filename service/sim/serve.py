"""``mavkin sim --serve URL``: the simulator as a live MAVLink endpoint.

Frames go out in real time (``speed`` 1) to any link transport; what comes
back is parsed, and MAV_CMD_SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM are
honoured for the simulated streams and acknowledged, as an autopilot would.
"""

from __future__ import annotations

import heapq
import sys
import time

from mavkin.mavlink.decode import decoder
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.messages import MSG_NAME
from mavkin.sim.simulator import Simulator
from mavkin.transport import open_transport, parse_link
from pymavlink.dialects.v20 import ardupilotmega as mavlink

_CMD_ID, _dec_cmd = decoder("COMMAND_LONG", "target_system", "command", "param1", "param2")
_RDS_ID, _dec_rds = decoder(
    "REQUEST_DATA_STREAM", "target_system", "req_stream_id", "req_message_rate", "start_stop"
)
_STREAMS = {
    1: ("RAW_IMU", "HIGHRES_IMU"),
    10: ("ATTITUDE",),
    6: ("GLOBAL_POSITION_INT",),
    2: ("GPS_RAW_INT",),
    11: ("VFR_HUD",),
}
SIMULATED = {
    "RAW_IMU",
    "HIGHRES_IMU",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "GPS_RAW_INT",
    "GLOBAL_POSITION_INT",
    "VFR_HUD",
}


def handle_incoming(sim: Simulator, frames, send) -> None:
    """Apply stream requests addressed to the simulated vehicle; ``send(bytes)`` replies."""
    cfg = sim.cfg
    for fr in frames:
        if fr.msgid == _CMD_ID:
            target, command, p1, p2 = _dec_cmd(fr.payload)
            if target not in (0, cfg.sysid) or command != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                continue
            name = MSG_NAME.get(int(p1))
            # as ArduPilot answers a message it does not send: FAILED
            result = mavlink.MAV_RESULT_ACCEPTED if name in SIMULATED else mavlink.MAV_RESULT_FAILED
            if name in SIMULATED:
                sim.interval_overrides[name] = p2 * 1e-6 if p2 > 0 else (0.0 if p2 < 0 else None)
            send(sim.command_ack(command, result, fr.sysid, fr.compid))
        elif fr.msgid == _RDS_ID:
            target, stream, rate, start = _dec_rds(fr.payload)
            if target not in (0, cfg.sysid):
                continue
            for name in _STREAMS.get(stream, ()):
                sim.interval_overrides[name] = (1.0 / rate) if start and rate > 0 else 0.0


# s of frames a simulated vehicle makes at a time. The making has a cost per block (the
# truth of every stream is computed a block at a time): in 0.1 s blocks a vehicle took
# 147 ms of CPU a second of flight, and one process could not serve 7 in real time; in
# 1 s blocks it takes 16 ms. A stream-rate request is honoured from the next block.
SERVE_BLOCK_S = 1.0


def merged_frames(sims: list[Simulator], duration: float | None, block: float = SERVE_BLOCK_S):
    """The frames of several simulated vehicles, in time order. Vehicle ``i`` of ``n``
    starts with a block of ``(i + 1) / n`` of ``block``, so that their blocks are made
    one after another through the second rather than all at its start (a burst that
    would hold back every vehicle's first frames). The frames are the same whatever the
    blocks."""
    n = len(sims)
    return heapq.merge(
        *(_staggered(s, block * (i + 1) / n, duration, block) for i, s in enumerate(sims)),
        key=lambda f: f[0],
    )


def _staggered(sim: Simulator, first: float, duration: float | None, block: float):
    if duration is not None and duration <= first:
        yield from sim.frames(duration, block=block)
        return
    yield from sim.frames(first, block=first)
    yield from sim.frames(None if duration is None else duration - first, block=block)


def serve(
    sim: Simulator | list[Simulator],
    url: str,
    duration: float | None = None,
    speed: float = 1.0,
    stop=None,
) -> int:
    """Play ``sim`` (one or several vehicles on one link) to ``url`` until ``duration``
    (None: for ever), Ctrl-C or ``stop.set()``."""
    sims = sim if isinstance(sim, list) else [sim]
    transport = open_transport(parse_link(url))
    framer = Framer()
    start = time.time()
    sent = 0
    what = sims[0].cfg.scenario if len(sims) == 1 else f"{len(sims)} vehicles"
    print(f"simulating {what} on {transport.describe} (Ctrl-C to stop)", file=sys.stderr)
    try:
        for t, raw in merged_frames(sims, duration):
            if stop is not None and stop.is_set():
                break
            if speed > 0:
                while True:
                    delay = start + t / speed - time.time()
                    data = transport.recv(max(0.0, min(delay, 0.05)))
                    if data:
                        frames = framer.feed(data)
                        for s in sims:  # each answers what is addressed to its sysid
                            handle_incoming(s, frames, transport.send)
                    if delay <= 0.05:
                        break
            transport.send(raw)
            sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        transport.close()
    print(f"sent {sent} frames", file=sys.stderr)
    return 0
