"""Hostile MAVLink byte streams for robustness tests and benchmarks.

Each case starts from a real frame (random payload bytes of a message in
pymavlink's dialect, MAVLink 1 or 2, signed or not) and is then damaged the
way a bad link or an attacker would: bit flips, truncation, a lying length
byte, over-long and short payloads with a valid CRC, unknown message ids,
unknown incompatibility flags, bad signatures, or plain random bytes. Frames
are built by hand, because pymavlink never encodes a wrong length or flag.

Deterministic: the same seed gives the same bytes on every machine.
"""

from __future__ import annotations

import hashlib
import random
import struct
from collections.abc import Iterator
from dataclasses import dataclass

from mavkin.mavlink.framing import CRC_EXTRA, PAYLOAD_LEN, crc_x25
from mavkin.mavlink.messages import MSG_ID
from mavkin.mavlink.signing import now_timestamp

# What each case is; "good" and the *_payload kinds carry a valid CRC.
KINDS = (
    "good",
    "signed",
    "bit_flip",
    "truncated",
    "length_lie",
    "long_payload",
    "short_payload",
    "unknown_msgid",
    "bad_flags",
    "bad_signature",
    "junk",
)

# The messages mavkin decodes, weighted up so that their handlers see the damage,
# beside every other id of the dialect.
HOT = tuple(
    MSG_ID[n]
    for n in (
        "HEARTBEAT", "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU",
        "ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD",
        "LOCAL_POSITION_NED", "SIMSTATE", "SIM_STATE", "SYSTEM_TIME", "COMMAND_ACK",
    )
    if n in MSG_ID
)  # fmt: skip
ALL_IDS = tuple(sorted(CRC_EXTRA))
V1_IDS = tuple(i for i in ALL_IDS if i < 256)

FUZZ_KEY = hashlib.sha256(b"mavkin fuzz").digest()  # the signing key of "signed" cases


@dataclass(frozen=True, slots=True)
class Case:
    """One fuzz case: the bytes, what was done to them, and the message id they began as."""

    kind: str
    data: bytes
    msgid: int
    version: int


def v1_frame(msgid: int, payload: bytes, *, sysid=1, compid=1, seq=0, extra=None) -> bytes:
    """A MAVLink 1 frame with a correct CRC (``extra`` overrides the message's CRC_EXTRA)."""
    header = bytes((len(payload), seq, sysid, compid, msgid))
    crc = crc_x25(header + payload, CRC_EXTRA.get(msgid, 0) if extra is None else extra)
    return b"\xfe" + header + payload + struct.pack("<H", crc)


def v2_frame(
    msgid: int,
    payload: bytes,
    *,
    sysid=1,
    compid=1,
    seq=0,
    incompat=0,
    extra=None,
    key: bytes | None = None,
    link_id=0,
    timestamp: int | None = None,
) -> bytes:
    """A MAVLink 2 frame with a correct CRC; signed (incompat bit 0, the MAVLink 2 signature)
    when ``key`` is given."""
    if key is not None:
        incompat |= 0x01
    header = bytes(
        (len(payload), incompat, 0, seq, sysid, compid, msgid & 0xFF, (msgid >> 8) & 0xFF)
    ) + bytes((msgid >> 16,))
    crc = crc_x25(header + payload, CRC_EXTRA.get(msgid, 0) if extra is None else extra)
    frame = b"\xfd" + header + payload + struct.pack("<H", crc)
    if key is None:
        return frame
    stamp = now_timestamp() if timestamp is None else timestamp
    signed = frame + bytes((link_id,)) + struct.pack("<Q", stamp)[:6]
    return signed + hashlib.sha256(key + signed).digest()[:6]


def _payload(rng: random.Random, msgid: int) -> bytes:
    size = PAYLOAD_LEN[msgid]
    # Mostly random bytes (NaN, inf and extreme values included by chance), sometimes
    # sparse, so that MAVLink 2's trailing-zero truncation is exercised.
    if rng.random() < 0.3:
        p = bytearray(size)
        for _ in range(rng.randint(0, max(1, size // 4))):
            p[rng.randrange(size)] = rng.randrange(256)
        return bytes(p)
    return rng.randbytes(size)


def _header_ids(rng: random.Random) -> dict:
    return {
        "sysid": rng.choice((1, 1, 1, 2, 255, rng.randrange(256))),
        "compid": rng.choice((1, 1, 0, 190, rng.randrange(256))),
        "seq": rng.randrange(256),
    }


def fuzz_case(rng: random.Random, timestamp: int | None = None) -> Case:
    """One random case (see KINDS); signed ones carry ``timestamp`` (signing units, 10 us
    since 2015), or the time now when None (for a checker that refuses old ones)."""
    kind = rng.choice(KINDS)
    if kind == "junk":
        n = rng.randint(1, 64)
        junk = bytearray(rng.randbytes(n))
        for _ in range(rng.randint(0, 3)):  # magic bytes make junk look like a frame start
            junk[rng.randrange(n)] = rng.choice((0xFD, 0xFE))
        return Case(kind, bytes(junk), -1, 0)
    msgid = rng.choice(HOT) if rng.random() < 0.5 else rng.choice(ALL_IDS)
    while kind == "long_payload" and PAYLOAD_LEN[msgid] >= 255:  # no room to be longer
        msgid = rng.choice(ALL_IDS)
    version = 1 if msgid < 256 and kind not in ("signed", "bad_signature", "bad_flags") else 2
    if version == 1 and rng.random() < 0.5:
        version = 2
    payload = _payload(rng, msgid)
    ids = _header_ids(rng)
    if version == 2 and kind not in ("long_payload", "short_payload"):
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 drops trailing zeros
    if kind == "long_payload":
        payload += rng.randbytes(rng.randint(1, 255 - len(payload)))
    elif kind == "short_payload":
        payload = payload[: rng.randrange(len(payload))]
    if kind == "unknown_msgid":
        msgid = rng.choice(
            [i for i in (rng.randrange(1 << 24) for _ in range(4)) if i not in CRC_EXTRA]
            or [(1 << 24) - 1]
        )
        if version == 1:
            msgid &= 0xFF
            if msgid in CRC_EXTRA:
                version = 2
                msgid = (1 << 24) - 1
        frame = (
            v1_frame(msgid, payload, extra=rng.randrange(256), **ids)
            if version == 1
            else v2_frame(msgid, payload, extra=rng.randrange(256), **ids)
        )
        return Case(kind, frame, msgid, version)
    if version == 1:
        frame = bytearray(v1_frame(msgid, payload, **ids))
    elif kind == "bad_flags":
        frame = bytearray(v2_frame(msgid, payload, incompat=rng.choice((2, 4, 0x80, 0xFE)), **ids))
    elif kind in ("signed", "bad_signature"):
        frame = bytearray(
            v2_frame(
                msgid, payload, key=FUZZ_KEY, link_id=rng.randrange(256), timestamp=timestamp, **ids
            )
        )
    else:
        frame = bytearray(v2_frame(msgid, payload, **ids))
    if kind == "bit_flip":
        for _ in range(rng.randint(1, 3)):
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
    elif kind == "truncated":
        frame = frame[: rng.randrange(1, len(frame))]
    elif kind == "length_lie":
        frame[1] = rng.choice([v for v in range(256) if v != frame[1]])
    elif kind == "bad_signature":
        # a wrong byte in the link id, the timestamp or the signature itself
        frame[len(frame) - 13 + rng.randrange(13)] ^= 1 << rng.randrange(8)
    return Case(kind, bytes(frame), msgid, version)


def fuzz_cases(seed: int, n: int, timestamp: int | None = None) -> Iterator[Case]:
    """``n`` cases from ``seed``: the same bytes every time when ``timestamp`` is given."""
    rng = random.Random(seed)
    for _ in range(n):
        yield fuzz_case(rng, timestamp)


__all__ = ["FUZZ_KEY", "KINDS", "Case", "fuzz_case", "fuzz_cases", "v1_frame", "v2_frame"]
