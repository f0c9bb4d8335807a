"""DataFlash records of chosen types decoded a whole column at a time.

pymavlink's ``DFReader_binary`` indexes a log when it opens it (where each record of
each type starts, found by pymavlink's compiled ``dfindexer``), reads its first
messages to set a clock, then parses one record at a time into a ``DFMessage`` whose
fields are looked up by name on every read. A ground station reads a few types of the
hundred a log holds: :func:`index_log` builds the same index with the same indexer and
pymavlink's own ``DFFormat``, and :class:`Records` decodes every record of a type in
one numpy view, giving the values DFReader's ``DFMessage`` gives, field for field
(``tests/test_dataflash_records.py`` holds it to that on the shared logs).

Values are as DFReader gives them: the ``c C e E`` fields divided by 100 and ``L`` by
1e7 (divided, as DFReader does, not multiplied: the same bits); strings cut at their
first NUL and decoded as UTF-8 (Latin-1 where that fails); FMTU multipliers change
units only, in DFReader as here.
"""

from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass

import numpy as np

# DataFlash format characters -> numpy (little-endian, packed) and the divisor DFReader
# applies; pymavlink's DFReader.FORMAT_TO_STRUCT
_TYPES = {
    "a": ("<i2", (32,)), "b": ("i1", ()), "B": ("u1", ()), "g": ("<f2", ()),
    "h": ("<i2", ()), "H": ("<u2", ()), "i": ("<i4", ()), "I": ("<u4", ()),
    "f": ("<f4", ()), "n": ("S4", ()), "N": ("S16", ()), "Z": ("S64", ()),
    "c": ("<i2", ()), "C": ("<u2", ()), "e": ("<i4", ()), "E": ("<u4", ()),
    "L": ("<i4", ()), "d": ("<f8", ()), "M": ("i1", ()), "q": ("<i8", ()),
    "Q": ("<u8", ()),
}  # fmt: skip
_DIVISORS = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1.0 / 1.0e-7}
_STRINGS = frozenset("nNZ")


class FormatError(ValueError):
    """A format record this decoder cannot lay out (an unknown character, or a length
    that disagrees with its fields)."""


@dataclass(frozen=True)
class Layout:
    """One record type's numpy layout: its body's dtype (the 3-byte header excluded) and
    how each named column becomes DFReader's value."""

    name: str
    dtype: np.dtype
    chars: dict[str, str]  # column -> its format character

    @classmethod
    def of(cls, fmt) -> Layout:
        """The layout of a DFReader ``DFFormat``."""
        names, formats, chars = [], [], {}
        for col, ch in zip(fmt.columns, fmt.format, strict=False):
            if ch not in _TYPES:
                raise FormatError(f"record {fmt.name}: format character {ch!r} is unknown")
            base, shape = _TYPES[ch]
            names.append(col)
            formats.append((base, shape) if shape else base)
            chars[col] = ch
        dtype = np.dtype({"names": names, "formats": formats})  # packed, as struct "<"
        if dtype.itemsize != fmt.len - 3:
            raise FormatError(
                f"record {fmt.name}: its fields take {dtype.itemsize} bytes, its FMT says "
                f"{fmt.len - 3}"
            )
        return cls(fmt.name, dtype, chars)


def _text(b: bytes) -> str:
    b = b.split(b"\0", 1)[0]
    try:
        return b.decode("utf-8")
    except UnicodeDecodeError:
        return b.decode("ISO-8859-1")


class Records:
    """Every record of one type at the given file offsets, by column.

    ``offsets`` are where the records start in the log (their 3-byte header included),
    in file order; ``rows`` their bodies in the layout's dtype."""

    def __init__(self, layout: Layout, offsets: np.ndarray, rows: np.ndarray) -> None:
        self.layout = layout
        self.offsets = offsets
        self._rows = rows

    @classmethod
    def read(cls, layout: Layout, data: np.ndarray, offsets: np.ndarray) -> Records:
        """The records of ``layout``'s type starting at ``offsets`` in ``data``."""
        n = layout.dtype.itemsize
        if len(offsets) and n:
            body = data[offsets[:, None] + np.arange(3, 3 + n)]
            rows = np.ascontiguousarray(body).view(layout.dtype).reshape(len(offsets))
        else:
            rows = np.zeros(len(offsets), layout.dtype)
        return cls(layout, offsets, rows)

    def __len__(self) -> int:
        return len(self.offsets)

    def has(self, col: str) -> bool:
        return col in self.layout.chars

    def array(self, col: str) -> np.ndarray:
        """A column as numbers (float64 where DFReader gives floats, else integers)."""
        ch = self.layout.chars[col]
        v = self._rows[col]
        div = _DIVISORS.get(ch)
        if div is not None:
            return v.astype(np.float64) / div
        if ch in "fgd":
            return v.astype(np.float64)
        if ch in _STRINGS:
            raise TypeError(f"{self.layout.name}.{col} is text: use column()")
        return v

    def column(self, col: str) -> list:
        """A column as the Python values DFReader's ``DFMessage`` gives."""
        ch = self.layout.chars[col]
        if ch in _STRINGS:
            return [_text(b) for b in self._rows[col].tolist()]
        return self.array(col).tolist()

    def column_or(self, col: str, default) -> list:
        """:meth:`column`, or ``default`` for every record where the log has no ``col``."""
        return self.column(col) if self.has(col) else [default] * len(self)

    def select(self, mask: np.ndarray) -> Records:
        """The records where ``mask`` is true."""
        return Records(self.layout, self.offsets[mask], self._rows[mask])


@dataclass
class LogIndex:
    """Where each record starts, by type id (``offsets``, file order), and each type's
    ``DFFormat`` (``formats``, the last FMT record of an id winning, as in DFReader);
    ``data`` is the log's bytes, mapped."""

    data: np.ndarray
    offsets: list[list[int]]
    formats: dict
    name_to_id: dict[str, int]

    def count(self, mtype: int) -> int:
        return len(self.offsets[mtype])


_FMT_TYPE, _FMT_LEN = 0x80, 89  # the FMT record describes itself: type 128, 89 bytes
_FMT_BODY = struct.Struct("<BB4s16s64s")  # Type, Length, Name, Format, Columns


JUNK_GAP = 1024  # bytes with no record header: junk (no DataFlash record is over 255)
MAX_PASSES = 64  # of the covered-record search; real logs settle in two or three


def _lengths(data: np.ndarray, fmts: np.ndarray) -> np.ndarray:
    """Record length by type, from the FMT records starting at ``fmts`` (FMT's own: 89)."""
    lengths = np.zeros(256, np.int64)
    lengths[_FMT_TYPE] = _FMT_LEN
    fmts = fmts[fmts + _FMT_LEN <= len(data)]
    lengths[data[fmts + 3]] = data[fmts + 4]  # Type and Length: FMT's first two fields
    return lengths


SEARCH_CHUNK = 1 << 24  # bytes searched at once: the bound on the search's own memory


def _headers(data: np.ndarray, release=None) -> np.ndarray:
    """Offsets of every ``A3 95`` pair with a type byte after it, in order; each chunk
    searched is handed to ``release(lo, hi)`` (the mapping's pages can go: a long log's
    junk need not stay in memory)."""
    n = len(data)
    out = []
    for lo in range(0, max(n - 2, 0), SEARCH_CHUNK):
        hi = min(lo + SEARCH_CHUNK, n - 2)
        a = np.flatnonzero(data[lo:hi] == 0xA3) + lo
        out.append(a[data[a + 1] == 0x95])
        if release is not None:
            release(lo, hi)
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def record_starts(data: np.ndarray, release=None) -> tuple[np.ndarray, np.ndarray]:
    """Where the records start and their types, as pymavlink's indexer finds them (a walk
    from byte 0: at a header ``A3 95 type`` of a type an FMT record gave a length, a
    record of that length; anywhere else, one byte on), found a whole array at a time.

    A header is taken unless an earlier taken record covers it; which are taken is
    settled by passes of a running maximum of record ends. Its cost is a few passes
    over the headers, whatever lies between them: a stretch of junk or of zeros costs a
    search for two bytes, where the indexer writes a line per byte of it."""
    hit = _headers(data, release)
    kinds = data[hit + 2]
    for _ in range(2):  # lengths from every FMT header, then from the FMT records taken
        lengths = _lengths(data, hit[kinds == _FMT_TYPE])
        length = lengths[kinds]
        known = length > 0
        starts, span = hit[known], length[known]
        keep = np.ones(len(starts), dtype=bool)
        for _ in range(MAX_PASSES):
            ends = np.maximum.accumulate(np.where(keep, starts + span, 0))
            now = np.ones(len(starts), dtype=bool)
            now[1:] = ends[:-1] <= starts[1:]
            if np.array_equal(now, keep):
                break
            keep = now
        starts = starts[keep]
        if np.array_equal(_lengths(data, starts[data[starts + 2] == _FMT_TYPE]), lengths):
            break
        hit, kinds = starts, data[starts + 2]
    return starts, data[starts + 2]


JUNK_STRIDE = 1 << 16  # bytes between the windows looked into for a record header


def _junk(mapped) -> bool:
    """Whether the log holds junk: a window of ``JUNK_GAP`` bytes, of one every
    ``JUNK_STRIDE``, with no record header in it (a log's records follow one another,
    none over 255 bytes). Junk shorter than the stride may go unseen: the indexer's
    lines for it are then at most that many."""
    size = len(mapped)
    return any(
        mapped.find(b"\xa3\x95", p, min(p + JUNK_GAP, size)) < 0
        for p in range(0, max(size - 2, 1), JUNK_STRIDE)
    )


def _stopped_early(data: np.ndarray, offsets: list[list[int]]) -> bool:
    """Whether the indexer's records end more than one record's span (255 bytes) before
    the file does: it stopped at a record it could not place, and more may follow."""
    last = max((o[-1] for o in offsets if o), default=-1)
    if last < 0:
        return len(data) > 255
    fmts = np.asarray(offsets[_FMT_TYPE], dtype=np.int64)
    end = last + int(_lengths(data, fmts)[data[last + 2]] if last + 2 < len(data) else 0)
    return len(data) - end > 255


def index_log(path: str) -> LogIndex:
    """The index of the DataFlash log at ``path``, as ``DFReader_binary`` makes it
    (without the clock it sets up from the first messages: mavkin reads each record's
    own time). Records whose format pymavlink cannot parse keep their offsets and get no
    format. Raises OSError or ValueError for a file that cannot be mapped or indexed."""
    from pymavlink import DFReader, dfindexer

    with open(path, "rb") as f:
        mapped = mmap.mmap(f.fileno(), 0, mmap.MAP_PRIVATE, mmap.PROT_READ)
    data = np.frombuffer(mapped, dtype=np.uint8)
    if not dfindexer.available:  # a pymavlink built without it: DFReader's own index
        r = DFReader.DFReader_binary(path, zero_time_base=True)
        return LogIndex(data, r.offsets, r.formats, r.name_to_id)
    offsets = None
    if not _junk(mapped):
        # FMT's Type and Length are its first two bytes after the 3-byte header
        offsets = dfindexer.build_offsets(memoryview(mapped), _FMT_TYPE, _FMT_LEN, 3, 4, 0xA3, 0x95)
        if _stopped_early(data, offsets):
            offsets = None
    if offsets is None:
        # pymavlink's indexer writes a line to stderr for every byte it skips (through a
        # long stretch of junk or zeros, that is most of the time), and stops for good at
        # a header of a type no FMT gave (one flipped bit in a type byte ends the log
        # there): the search takes the rest, skipping what is not a record
        def release(lo: int, hi: int) -> None:
            mapped.madvise(mmap.MADV_DONTNEED, lo, hi - lo)  # read again if needed

        starts, kinds = record_starts(data, release)
        offsets = [[] for _ in range(256)]
        for k in np.unique(kinds).tolist():
            offsets[k] = starts[kinds == k].tolist()
    formats = {_FMT_TYPE: DFReader.DFFormat(_FMT_TYPE, "FMT", _FMT_LEN, "BBnNZ",
                                           "Type,Length,Name,Format,Columns")}  # fmt: skip
    name_to_id = {"FMT": _FMT_TYPE}
    size = len(data)
    for ofs in offsets[_FMT_TYPE]:
        if ofs + _FMT_LEN > size:
            break
        ftype, length, name, fmt, cols = _FMT_BODY.unpack_from(mapped, ofs + 3)
        try:
            f = DFReader.DFFormat(
                ftype, DFReader.null_term(name), length, DFReader.null_term(fmt),
                DFReader.null_term(cols), oldfmt=formats.get(ftype),
            )  # fmt: skip
        except Exception:  # an unknown format character: that type is not readable
            continue
        formats[ftype] = f
        name_to_id[f.name] = ftype
    return LogIndex(data, offsets, formats, name_to_id)


__all__ = ["FormatError", "Layout", "LogIndex", "Records", "index_log", "record_starts"]
