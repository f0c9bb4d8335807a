"""Zenoh session options of the command line, and the zenoh config they make."""

from __future__ import annotations

import json
from dataclasses import dataclass, field


class ZenohConfigError(ValueError):
    """A zenoh option or config file that zenoh does not accept; the message says which."""


# Where the zenoh nodes of one machine meet when told nothing else: zenoh's own port, on
# loopback. A node is then reachable from this machine only, and finds no one by multicast
# (a LAN's strangers would find it too): reaching further is asked for with --zenoh-listen,
# --zenoh-connect or --zenoh-scouting on.
LOCAL = "tcp/127.0.0.1:7447"
ANY_LOCAL = "tcp/127.0.0.1:0"


@dataclass
class ZenohOptions:
    enabled: bool = True
    mode: str = "peer"  # peer | client | router
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    prefix: str = "mavkin"
    rate_hz: float = 50.0  # estimate keys; 0 = every IMU sample
    config_file: str | None = None
    scouting: bool | None = None  # multicast scouting; None: off

    def multicast(self) -> bool:
        return bool(self.scouting)

    def endpoints(self, taken: bool = False) -> tuple[list[str], list[str]]:
        """``(listen, connect)`` when no config file says otherwise: what was given, else
        :data:`LOCAL` (a peer or router listens there, a client connects there). ``taken``:
        :data:`LOCAL` is another node's (a router, another mavkin), so a peer connects to
        it and listens on a free loopback port instead."""
        listen, connect = list(self.listen), list(self.connect)
        if self.mode == "client":
            return [], connect or [LOCAL]
        if not listen:
            listen = [ANY_LOCAL] if taken else [LOCAL]
        if taken and LOCAL not in connect:
            connect.append(LOCAL)
        return listen, connect


RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


def connectivity(session) -> dict[str, int]:
    """How many zenoh routers and peers the session is connected to now."""
    info = session.info
    return {"routers": len(list(info.routers_zid())), "peers": len(list(info.peers_zid()))}


def make_config(opts: ZenohOptions, taken: bool = False):
    """A ``zenoh.Config``: the file as given (if any), then the command-line options
    (without a file, :meth:`ZenohOptions.endpoints`)."""
    import zenoh

    try:
        cfg = zenoh.Config.from_file(opts.config_file) if opts.config_file else zenoh.Config()
    except Exception as exc:  # zenoh raises its own ZError with the parser's message
        raise ZenohConfigError(f"zenoh config {opts.config_file!r}: {exc}") from None
    if opts.config_file:
        listen, connect = opts.listen, opts.connect
    else:
        listen, connect = opts.endpoints(taken)
    try:
        if opts.mode != "peer" or not opts.config_file:
            cfg.insert_json5("mode", json.dumps(opts.mode))
        if connect:
            cfg.insert_json5("connect/endpoints", json.dumps(connect))
        if listen:
            cfg.insert_json5("listen/endpoints", json.dumps(listen))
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
    """A zenoh session. A peer told nothing of where to listen takes :data:`LOCAL`, or, when
    another node holds it, connects to that node."""
    import zenoh

    try:
        return zenoh.open(make_config(opts))
    except Exception as exc:
        first = exc
    if opts.mode == "peer" and not opts.listen and not opts.config_file:
        try:
            return zenoh.open(make_config(opts, taken=True))
        except Exception as exc:
            first = exc
    listen, connect = (opts.listen, opts.connect) if opts.config_file else opts.endpoints()
    where = ", ".join(listen or connect) or opts.mode
    raise ZenohConfigError(f"cannot open a zenoh session ({where}): {first}") from None
