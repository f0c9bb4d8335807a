"""Payload decoding for the messages mavkin consumes, straight from the frame bytes.

Uses pymavlink's own per-message ``struct`` (wire order) and maps field names
to positions once, so decoding a hot message is one ``unpack`` and a few
index lookups instead of building a pymavlink message object. The values
are identical to pymavlink's (tests/test_decode.py proves it field by field).
"""

from __future__ import annotations

from collections.abc import Callable
from operator import itemgetter

from pymavlink.dialects.v20 import ardupilotmega as dialect


def field_positions(msgname: str) -> tuple[int, dict[str, int], Callable]:
    """``(msgid, {field: index into the unpacked tuple}, unpack)`` of a message.

    Array fields map to the index of their first element.
    """
    cls = next(c for c in dialect.mavlink_map.values() if c.msgname == msgname)
    # Wire order is by type size; cls.orders maps declared field i -> wire slot.
    starts = []
    pos = 0
    for length in cls.lengths:
        starts.append(pos)
        pos += length
    names = {}
    for i, name in enumerate(cls.fieldnames):
        names[name] = starts[cls.orders[i]]
    return cls.id, names, cls.unpacker.unpack


def decoder(msgname: str, *fields: str) -> tuple[int, Callable[[bytes], tuple]]:
    """``(msgid, decode)`` where ``decode(payload)`` returns the named fields in order."""
    msgid, pos, unpack = field_positions(msgname)
    missing = [f for f in fields if f not in pos]
    if missing:
        raise KeyError(f"{msgname} has no field(s) {missing}")
    idx = tuple(pos[f] for f in fields)
    if len(idx) == 1:
        (only,) = idx

        def decode(payload: bytes) -> tuple:
            return (unpack(payload)[only],)

        return msgid, decode
    pick = itemgetter(*idx)  # a tuple of the named fields, in C

    def decode(payload: bytes) -> tuple:
        return pick(unpack(payload))

    return msgid, decode
