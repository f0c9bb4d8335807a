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
        # silently ignored before: a log ends by itself, a link runs until it is stopped
        raise SourceError(
            f"--duration is for the simulator (sim, sim:SCENARIO), not {spec!r}: a log "
            "replays to its end, a link runs until Ctrl-C or SIGTERM"
        )
    lower = s.lower()
    if lower.endswith(LOG_SUFFIXES) or os.path.isfile(s):
        if not os.path.exists(s):
            raise SourceError(f"log file not found: {s!r}")
        if lower.endswith(".bin"):
            from mavkin.sources.dataflash import DataFlashSource

            return DataFlashSource(s)
        if lower.endswith(".ulg"):
            from mavkin.sources.ulog import ULogSource

            return ULogSource(s)
        from mavkin.sources.tlog import TlogSource

        return TlogSource(s)
    from mavkin.sources.link import LinkSource

    return LinkSource(s, **link_options)


__all__ = ["LOG_SUFFIXES", "Source", "SourceError", "open_source"]
