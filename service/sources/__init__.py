"""Sources: one module per transport or log format, all feeding one ingestion step."""

from __future__ import annotations

import os

from mavkin.sources.base import Source, SourceError

LOG_SUFFIXES = (".tlog", ".bin", ".ulg")


def open_source(
    spec: str, *, speed: float = 1.0, sim_config=None, duration=None, **link_options
) -> Source:
    """Open what the command line names: ``sim[:SCENARIO]``, a log file, or a link.

    Raises :class:`SourceError` with a message that names the input and what to do.
    """
    s = spec.strip()
    if s == "sim" or s.startswith("sim:"):
        from mavkin.sim import SimConfig
        from mavkin.sources.sim import SimSource

        cfg = sim_config or SimConfig()
        if ":" in s:
            cfg.scenario = s.split(":", 1)[1]
        try:
            return SimSource(cfg, speed=speed if speed > 0 else 0.0, duration=duration)
        except ValueError as exc:
            raise SourceError(str(exc)) from None
    if duration is not None:
        # a mistake to say, not to ignore: a log ends by itself, a link runs until stopped
        raise SourceError(
            f"--duration is for the simulator (sim, sim:SCENARIO), not {spec!r}: a log "
            "replays to its end, a link runs until Ctrl-C or SIGTERM"
        )
    lower = s.lower()
    # a device path is a serial link (parse_link), anything else that exists is a log
    if lower.endswith(LOG_SUFFIXES) or (os.path.lexists(s) and not s.startswith("/dev/")):
        check_log_file(s)
        kind = log_kind(s)
        if kind == "bin":
            from mavkin.sources.dataflash import DataFlashSource

            return DataFlashSource(s)
        if kind == "ulg":
            from mavkin.sources.ulog import ULogSource

            return ULogSource(s)
        from mavkin.sources.tlog import TlogSource

        return TlogSource(s)
    from mavkin.sources.link import LinkSource

    return LinkSource(s, **link_options)


SNIFF_BYTES = 256 * 1024  # what is read of a file to tell its format
ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_HEAD = b"\xa3\x95\x80"  # a DataFlash log begins with its FMT records


def log_kind(path: str) -> str:
    """``"tlog"``, ``"bin"`` or ``"ulg"`` by what the file's bytes are, not its name: a
    ULog header, a DataFlash format record, or MAVLink frames with a good CRC in its
    first ``SNIFF_BYTES``. Anything else (text, HTML, random bytes, an empty file) is a
    :class:`SourceError` that says what was looked for."""
    from mavkin.mavlink.framing import Framer

    with open(path, "rb") as f:
        head = f.read(SNIFF_BYTES)
    if not head:
        raise SourceError(f"{path!r} is empty: not a log")
    if head.startswith(ULOG_MAGIC):
        return "ulg"
    if head.startswith(DATAFLASH_HEAD):
        return "bin"
    frames = Framer().feed(head)
    # random bytes hold a frame with a good CRC about once in 64k candidates: a log holds
    # three, or is mostly frames (a tiny one)
    if len(frames) >= 3 or sum(len(f.raw) for f in frames) >= 0.5 * len(head):
        return "tlog"
    raise SourceError(
        f"{path!r} is not a log: in its first {len(head):,} bytes no MAVLink frame with a "
        "good CRC (tlog), no DataFlash format record (.bin) and no ULog header (.ulg)"
    )


def check_log_file(path: str) -> None:
    """A log is a regular file: a FIFO would block the replay for ever, a device never
    ends, a folder is for ``analyze``; each is named for what it is."""
    import stat

    if os.path.islink(path) and not os.path.exists(path):
        raise SourceError(f"{path!r} is a link to {os.readlink(path)!r}, which does not exist")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise SourceError(f"log file not found: {path!r}") from None
    except OSError as exc:
        raise SourceError(f"cannot read {path!r}: {exc.strerror}") from None
    if stat.S_ISREG(mode):
        return
    what = (
        "a FIFO" if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
        else "a folder (give its logs to 'mavkin analyze')" if stat.S_ISDIR(mode)
        else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
    )  # fmt: skip
    hint = " (a serial link is DEVICE,BAUD, e.g. /dev/ttyACM0,115200)" if "device" in what else ""
    raise SourceError(f"{path!r} is {what}, not a log file{hint}")


__all__ = ["LOG_SUFFIXES", "Source", "SourceError", "check_log_file", "log_kind", "open_source"]
