"""Is there an autopilot's HEARTBEAT in these bytes? (For a link choosing its peer.)"""

from __future__ import annotations

from mavkin.mavlink.decode import decoder
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.messages import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS
from mavkin.mavlink.signing import signed_with

_HB_ID, _dec = decoder("HEARTBEAT", "type", "autopilot")


def autopilot_heartbeat(data: bytes, key: bytes | None = None) -> int | None:
    """The system id of the first CRC-valid HEARTBEAT of a vehicle in ``data`` (a whole
    datagram): not a ground station's (MAV_TYPE_GCS) and not MAV_AUTOPILOT_INVALID; with
    ``key``, one signed with it (``--signed-only``: an unsigned sender cannot take the
    link). None when there is none."""
    framer = Framer()
    for frame in framer.feed(data) + framer.flush():
        if frame.msgid == _HB_ID and (key is None or signed_with(frame.raw, key)):
            vtype, autopilot = _dec(frame.payload)
            if vtype != MAV_TYPE_GCS and autopilot != MAV_AUTOPILOT_INVALID:
                return frame.sysid
    return None
