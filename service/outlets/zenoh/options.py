"""Zenoh session options of the command line, and the zenoh config they make."""

from __future__ import annotations

import json
from dataclasses import dataclass, field


class ZenohConfigError(ValueError):
    """A zenoh option or config file that zenoh does not accept; the message says which."""


@dataclass
class ZenohOptions:
    enabled: bool = True
    mode: str = "peer"  # peer | client | router
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    prefix: str = "mavkin"
    rate_hz: float = 50.0  # estimate keys; 0 = every IMU sample
    config_file: str | None = None
    scouting: bool | None = (
        None  # multicast scouting; None: on only for a peer with no --zenoh-connect
    )

    def multicast(self) -> bool:
        if self.scouting is not None:
            return self.scouting
        return self.mode == "peer" and not self.connect


RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


def connectivity(session) -> dict[str, int]:
    """How many zenoh routers and peers the session is connected to now."""
    info = session.info
    return {"routers": len(list(info.routers_zid())), "peers": len(list(info.peers_zid()))}


def make_config(opts: ZenohOptions):
    """A ``zenoh.Config``: the file as given (if any), then the command-line options."""
    import zenoh

    try:
        cfg = zenoh.Config.from_file(opts.config_file) if opts.config_file else zenoh.Config()
    except Exception as exc:  # zenoh raises its own ZError with the parser's message
        raise ZenohConfigError(f"zenoh config {opts.config_file!r}: {exc}") from None
    try:
        if opts.mode != "peer" or not opts.config_file:
            cfg.insert_json5("mode", json.dumps(opts.mode))
        if opts.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(opts.connect))
        if opts.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(opts.listen))
        if not opts.config_file or opts.scouting is not None:
            cfg.insert_json5("scouting/multicast/enabled", json.dumps(opts.multicast()))
        if not opts.config_file:
            # a lost router is tried again every second at most (zenoh's default backs off
            # to 4 s): publishing resumes within about a second of its return
            cfg.insert_json5("connect/retry", json.dumps(RETRY))
    except Exception as exc:
        raise ZenohConfigError(f"bad zenoh option: {exc}") from None
    return cfg


def open_session(opts: ZenohOptions):
    import zenoh

    cfg = make_config(opts)
    try:
        return zenoh.open(cfg)
    except Exception as exc:
        where = ", ".join(opts.listen or opts.connect) or opts.mode
        raise ZenohConfigError(f"cannot open a zenoh session ({where}): {exc}") from None
