"""MAVLink v1/v2 framing: split a byte stream into CRC-checked frames.

pymavlink's parser drops a whole claimed frame length when a frame fails its
CRC, which can swallow good frames that follow junk that happened to start
with a magic byte. This framer resynchronises one byte at a time instead and
still counts each real bad frame once: a failed candidate is kept pending
until either a good frame starts inside its claimed span (then it was junk)
or the scan passes its end (then it was a bad frame, counted by cause and
message id).

The CRC is the MAVLink X.25 (CRC-16/MCRF4XX) with the message's CRC_EXTRA
from pymavlink's dialect; ``fastcrc`` computes it when installed (pymavlink
uses the same), else pymavlink's pure-Python one.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

from mavkin.counting import BoundedCounter
from pymavlink.dialects.v20 import ardupilotmega as dialect

try:  # the one-whole-frame path in C, where pip built it (setup.py)
    from mavkin.mavlink import _framing
except ImportError:  # pragma: no cover - exercised only without the build
    _framing = None

try:  # the same CRC function pymavlink picks
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - exercised only without fastcrc
    _mcrf4xx = None

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
_MAGIC = re.compile(b"[\xfd\xfe]")
_SIGNED = 0x01
SIGNATURE_LEN = 13

CRC_EXTRA: dict[int, int] = {mid: cls.crc_extra for mid, cls in dialect.mavlink_map.items()}


_KINDS = ("header", "crc", "unknown", "truncated")  # scan's kinds of failed candidate


def _scan_reference(buf, i: int, n: int, final: bool, pend_end: int) -> tuple[int, int, int, int]:
    """The next decision of :meth:`Framer.feed`'s scan from ``i``, in Python: the
    reference of ``_framing.scan`` (its comment says what the codes and ``pend_end``
    mean); failed candidates while one is pending are passed over, as the C does."""
    pending = pend_end != -1
    while True:
        m = _MAGIC.search(buf, i)
        i = n if m is None else m.start()
        if pend_end >= 0 and i >= pend_end:
            return 1, i, 0, 0
        if m is None:
            return 0, n, 0, 0
        if n - i < 3:
            return 3, i, 0, 0
        magic = buf[i]
        plen = buf[i + 1]
        if magic == MAGIC_V1:
            hlen = 6
            total = 8 + plen
        else:
            hlen = 10
            flags = buf[i + 2]
            if flags & ~_SIGNED:
                # unknown flags: the frame cannot be read; its span is claimed as
                # pymavlink claims it (signature included when bit 0 is set)
                if not pending:
                    span = 12 + plen + (SIGNATURE_LEN if flags & _SIGNED else 0)
                    return 4, i, i + span, 0xFFFFFF
                i += 1
                continue
            total = 12 + plen + (SIGNATURE_LEN if flags & _SIGNED else 0)
        if n - i < total:
            if not final:
                return 3, i, 0, 0
            if not pending:
                return 4, i, n, (3 << 24) | 0xFFFFFF
            i += 1
            continue
        msgid = (
            buf[i + 5] if magic == MAGIC_V1 else buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        )
        extra = CRC_EXTRA.get(msgid)
        end_payload = i + hlen + plen
        if extra is not None and (buf[end_payload] | (buf[end_payload + 1] << 8)) == crc_x25(
            bytes(buf[i + 1 : end_payload]), extra
        ):
            return 2, i, total, 0
        if not pending:
            return 4, i, i + total, ((2 if extra is None else 1) << 24) | (msgid & 0xFFFFFF)
        i += 1


def crc_x25(data: bytes, extra: int) -> int:
    """MAVLink checksum of ``data`` (header after the magic byte, and payload) plus CRC_EXTRA."""
    if _mcrf4xx is not None:
        return _mcrf4xx(bytes((extra,)), _mcrf4xx(data))
    c = dialect.x25crc(data)
    c.accumulate(bytes((extra,)))
    return c.crc


@dataclass(slots=True)
class Frame:
    """One good frame: header fields, the payload (exactly the message's full size:
    zero-padded, as MAVLink 2 truncates trailing zeros, or cut to size when the
    sender's dialect is longer) and the raw bytes."""

    msgid: int
    sysid: int
    compid: int
    seq: int
    version: int
    payload: bytes
    raw: bytes


@dataclass
class FramingStats:
    """Counts of what the framer saw. ``bad_crc`` and ``unknown_msgid`` are by message id."""

    bytes_in: int = 0
    frames: int = 0
    junk_bytes: int = 0
    bad_crc: BoundedCounter = field(default_factory=BoundedCounter)
    unknown_msgid: BoundedCounter = field(default_factory=BoundedCounter)
    bad_header: int = 0
    truncated_bytes: int = 0
    v1_frames: int = 0
    v2_frames: int = 0
    signed_frames: int = 0
    long_payload: int = 0

    def as_dict(self) -> dict:
        return {
            "bytes_in": self.bytes_in,
            "frames": self.frames,
            "mavlink1_frames": self.v1_frames,
            "mavlink2_frames": self.v2_frames,
            "signed_frames": self.signed_frames,
            "junk_bytes": self.junk_bytes,
            "bad_crc": sum(self.bad_crc.values()),
            "bad_crc_by_msgid": _by_id(self.bad_crc),
            "unknown_msgid": sum(self.unknown_msgid.values()),
            "unknown_msgid_by_id": _by_id(self.unknown_msgid),
            "bad_header": self.bad_header,
            "truncated_bytes": self.truncated_bytes,
            "long_payload": self.long_payload,
        }


def _by_id(c: BoundedCounter) -> dict[str, int]:
    # ids in numeric order, then "other" (ids past the counter's limit)
    return {str(k): v for k, v in sorted(c.items(), key=lambda kv: (isinstance(kv[0], str), kv[0]))}


# Full payload length of every known message (for zero padding of truncated MAVLink 2).
PAYLOAD_LEN: dict[int, int] = {mid: cls.unpacker.size for mid, cls in dialect.mavlink_map.items()}

# ``MAVKIN_PURE_PYTHON=1`` runs the reference, as for the kinematics kernels
COMPILED = _framing is not None and os.environ.get("MAVKIN_PURE_PYTHON") != "1"
if _framing is not None:
    _framing.configure(CRC_EXTRA, PAYLOAD_LEN, Frame)


class Framer:
    """Incremental framer: ``feed(bytes) -> list[Frame]``; ``flush()`` at end of stream.

    Every input byte ends up in a good frame, a bad frame (counted per frame in
    ``bad_crc``/``unknown_msgid``/``bad_header``), ``junk_bytes`` or, at the
    end, ``truncated_bytes``.
    """

    def __init__(self, compiled: bool | None = None) -> None:
        """``compiled``: the scan in C (``_framing.scan``, the default where built) or its
        Python reference (``_scan_reference``)."""
        self.compiled = COMPILED if compiled is None else compiled and COMPILED
        self._buf = bytearray()
        self.stats = FramingStats()
        # Failed candidate not yet judged: (start, end, kind, msgid), start == 0
        # between calls because the buffer is kept from there.
        self._pending: tuple[int, int, str, int] | None = None
        self._resume = 0

    @property
    def buffered(self) -> int:
        """Bytes held back for a frame not yet complete (at most one frame's span)."""
        return len(self._buf)

    def _count_bad(self, kind: str, msgid: int) -> None:
        if kind == "crc":
            self.stats.bad_crc.add(msgid)
        elif kind == "unknown":
            self.stats.unknown_msgid.add(msgid)
        else:
            self.stats.bad_header += 1

    def _good(self, buf, i: int, total: int) -> Frame:
        """The good frame of ``total`` bytes at ``buf[i]`` (its CRC checked), counted."""
        stats = self.stats
        magic = buf[i]
        plen = buf[i + 1]
        if magic == MAGIC_V1:
            hlen, msgid = 6, buf[i + 5]
        else:
            hlen, msgid = 10, buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        end_payload = i + hlen + plen
        size = PAYLOAD_LEN[msgid]
        payload = bytes(buf[i + hlen : end_payload])
        if plen < size:
            payload += bytes(size - plen)
        elif plen > size:
            # A newer dialect's extension fields (or a lie): keep what we know, as
            # pymavlink does, so the decoder always unpacks exactly ``size`` bytes.
            payload = payload[:size]
            stats.long_payload += 1
        if magic == MAGIC_V1:
            stats.v1_frames += 1
            sysid, compid, seq, version = buf[i + 3], buf[i + 4], buf[i + 2], 1
        else:
            stats.v2_frames += 1
            stats.signed_frames += total - 12 - plen == SIGNATURE_LEN
            sysid, compid, seq, version = buf[i + 5], buf[i + 6], buf[i + 4], 2
        stats.frames += 1
        return Frame(msgid, sysid, compid, seq, version, payload, bytes(buf[i : i + total]))

    def _whole(self, data: bytes) -> Frame | None:
        """``data`` as one good frame and nothing else (a tlog record, a datagram), or None
        for the general path: what that path would make of it, without the scan. The C
        path where built (``COMPILED``), else :meth:`_whole_reference`."""
        if not self.compiled:
            return self._whole_reference(data)
        r = _framing.whole(data)
        if r is None:
            return None
        frame, flags = r
        stats = self.stats
        stats.frames += 1
        if frame.version == 1:
            stats.v1_frames += 1
        else:
            stats.v2_frames += 1
        if flags:
            stats.long_payload += flags & 1
            stats.signed_frames += flags >> 1
        return frame

    def _whole_reference(self, data: bytes) -> Frame | None:
        """:meth:`_whole` in Python: the reference the C is tested against."""
        n = len(data)
        if n < 8:
            return None
        magic = data[0]
        plen = data[1]
        if magic == MAGIC_V1:
            if n != 8 + plen:
                return None
            hlen, msgid = 6, data[5]
        elif magic == MAGIC_V2:
            flags = data[2]
            if flags & ~_SIGNED or n != 12 + plen + (SIGNATURE_LEN if flags & _SIGNED else 0):
                return None
            hlen, msgid = 10, data[7] | (data[8] << 8) | (data[9] << 16)
        else:
            return None
        extra = CRC_EXTRA.get(msgid)
        end = hlen + plen
        if extra is None or (data[end] | (data[end + 1] << 8)) != crc_x25(data[1:end], extra):
            return None
        return self._good(data, 0, n)

    def feed(self, data: bytes, final: bool = False) -> list[Frame]:
        """Frames completed by ``data``. With ``final`` (end of stream) a candidate that
        claims more bytes than remain is skipped instead of waited for."""
        stats = self.stats
        if not self._buf and self._pending is None and not final:
            frame = self._whole(data)
            if frame is not None:
                stats.bytes_in += len(data)
                return [frame]
        stats.bytes_in += len(data)
        buf = self._buf
        buf += data
        n = len(buf)
        out: list[Frame] = []
        pending = self._pending
        i = self._resume
        acc = 0  # first byte not yet accounted for
        scan = _framing.scan if self.compiled else _scan_reference
        while True:
            # -1: no failed candidate pending; -2: one no position judges ("truncated"
            # claims up to n: flush() judges it)
            pend_end = -1 if pending is None else -2 if pending[2] == "truncated" else pending[1]
            code, at, a, b = scan(buf, i, n, final, pend_end)
            if code == 1:
                # Scanned past a failed candidate without a good frame inside: a bad frame.
                # Judged before the candidate at i, which may be the next bad frame.
                self._count_bad(pending[2], pending[3])
                stats.junk_bytes += pending[0] - acc
                acc = pending[1]
                pending = None
                i = at
                continue
            if code == 2:  # a good frame at i
                # (a failed candidate still pending overlaps this good frame: it was junk)
                stats.junk_bytes += at - acc
                pending = None
                out.append(self._good(buf, at, a))
                i = at + a
                acc = i
                continue
            if code == 4:
                kind = _KINDS[b >> 24]
                pending = (at, a, kind, -1 if kind in ("header", "truncated") else b & 0xFFFFFF)
                i = at + 1
                continue
            i = at  # 0: no candidate left; 3: the candidate at i waits for more bytes
            break
        keep = pending[0] if pending is not None else i
        if keep > acc:
            stats.junk_bytes += keep - acc
        del buf[:keep]
        if pending is not None:
            pending = (0, pending[1] - keep, pending[2], pending[3])
        self._pending = pending
        self._resume = i - keep
        return out

    def flush(self) -> list[Frame]:
        """End of stream: returns the frames still in the buffer behind a candidate
        that claimed more bytes than remain; counts a pending bad frame; the
        bytes of an incomplete last frame are ``truncated_bytes``."""
        out = self.feed(b"", final=True)
        rest = len(self._buf)
        p = self._pending
        if p is not None and p[2] != "truncated" and p[1] <= rest:
            self._count_bad(p[2], p[3])
            self.stats.junk_bytes += rest - p[1]
        else:
            self.stats.truncated_bytes += rest
        self._pending = None
        self._resume = 0
        self._buf.clear()
        return out
