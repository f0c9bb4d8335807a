"""MAVLink 2 message signing: the key, and checking incoming signatures.

A signed frame ends with 13 bytes: link id, a 48-bit timestamp (10 us units since
2015-01-01) and the first 6 bytes of SHA-256(key + the frame up to the timestamp).
A stream (link id, sysid, compid) must never go back in time: a replayed frame fails.
The key is secret: nothing here logs or prints it.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from collections import OrderedDict

from mavkin.mavlink.framing import SIGNATURE_LEN, Frame

EPOCH_2015 = 1420070400  # 2015-01-01T00:00:00Z, the signing timestamp's epoch
MAX_STREAMS = 256  # streams whose last timestamp we remember (a sender picks them)
NEW_STREAM_SLACK = 60 * 100_000  # a new stream may be a minute behind (units of 10 us)


class SigningKeyError(ValueError):
    """The key file is missing or unreadable; the message says so (never the key)."""


def load_key(path: str) -> bytes:
    """The 32-byte secret key from ``path``: 32 raw bytes, 64 hex digits, or a passphrase
    (hashed with SHA-256, as MAVProxy and QGroundControl do)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise SigningKeyError(
            f"cannot read the signing key file {path!r}: {exc.strerror or exc}"
        ) from None
    if len(data) == 32:
        return data
    text = data.decode("utf-8", errors="replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    if not text:
        raise SigningKeyError(f"the signing key file {path!r} is empty")
    return hashlib.sha256(text.encode()).digest()


def now_timestamp() -> int:
    """The current signing timestamp (10 us units since 2015-01-01)."""
    return int((time.time() - EPOCH_2015) * 100_000)


def signed_with(raw: bytes, key: bytes) -> bool:
    """Whether a whole frame (MAVLink 2, its raw bytes) carries a signature made with
    ``key``; its timestamp is not checked here (:class:`SignatureChecker` does that)."""
    if len(raw) < 12 + SIGNATURE_LEN or raw[0] != 0xFD or not raw[2] & 0x01:
        return False
    return hmac.compare_digest(hashlib.sha256(key + raw[:-6]).digest()[:6], raw[-6:])


class SignatureChecker:
    """``check(frame)`` -> None when the frame is signed with our key and newer than the
    last one of its stream, else the cause: ``unsigned``, ``bad signature``, ``replayed``."""

    def __init__(self, key: bytes) -> None:
        self._key = key
        self._last: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self._now = now_timestamp()

    def __repr__(self) -> str:  # never the key
        return f"SignatureChecker(streams={len(self._last)})"

    def check(self, frame: Frame) -> str | None:
        raw = frame.raw
        if frame.version != 2 or not raw[2] & 0x01 or len(raw) < 12 + SIGNATURE_LEN:
            return "unsigned"
        link_id = raw[-13]
        lo, hi = struct.unpack("<IH", raw[-12:-6])
        stamp = lo | (hi << 32)
        if hashlib.sha256(self._key + raw[:-6]).digest()[:6] != raw[-6:]:
            return "bad signature"
        stream = (link_id, frame.sysid, frame.compid)
        last = self._last.get(stream)
        if last is not None:
            if stamp <= last:
                return "replayed"
            self._last.move_to_end(stream)
        elif stamp + NEW_STREAM_SLACK < self._now:
            return "replayed"
        self._last[stream] = stamp
        self._now = max(self._now, stamp)
        if len(self._last) > MAX_STREAMS:
            self._last.popitem(last=False)
        return None


def strip_setup_signing(frame: Frame) -> bool:
    """True when a frame may be recorded: SETUP_SIGNING (msgid 256) carries a key."""
    return frame.msgid != 256


__all__ = [
    "SignatureChecker",
    "SigningKeyError",
    "load_key",
    "now_timestamp",
    "strip_setup_signing",
]
