"""``mavkin run``: the live service on one asyncio loop.

``mavkin run SOURCE``: a source, ingestion, the per-vehicle pipelines, and their
outlets (the web API and dashboard, zenoh, the recorder). ``mavkin run zenoh``:
no source of its own; the vehicles of every ingest node on a zenoh network,
served by the same API and dashboard.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass, field

from mavkin.mavlink.signing import load_key, strip_setup_signing
from mavkin.outlets.web.app import create_app, web_server
from mavkin.outlets.web.context import ActionError, WebContext
from mavkin.outlets.web.security import allowed_hosts, is_loopback
from mavkin.outlets.zenoh.options import ZenohOptions, connectivity, open_session
from mavkin.replay import ReplayControl, ReplayError
from mavkin.session import Session
from mavkin.sim import SimConfig
from mavkin.sources import SourceError, open_source
from mavkin.sources.tlog import TlogWriter
from mavkin.vehicle.pipeline import PipelineSettings
from mavkin.view.store import VehicleStore


@dataclass
class RunOptions:
    """Everything ``mavkin run`` is told (the CLI builds it; tests may too)."""

    source: str = "sim"
    http: tuple[str, int] = ("127.0.0.1", 8000)
    token: str | None = None
    insecure: bool = False
    cors: list[str] = field(default_factory=list)
    allow_hosts: list[str] = field(default_factory=list)  # --allow-host: Host names besides --http
    ws_compression: bool = True  # per-message deflate on the websocket
    web_process: bool = False  # the web outlet in a child process (mavkin.outlets.web.process)
    tiles: str | None = None  # --tiles: a folder of map tiles, Z/X/Y.png
    speed: float = 1.0
    record: str | None = None
    duration: float | None = None
    gcs_sysid: int = 255
    out: list[str] = field(default_factory=list)  # --out: forwarding endpoints of a link
    passive: bool = False  # --passive: send the vehicle nothing of ours
    max_vehicles: int = 32  # --max-vehicles: pipelines at most
    forget_after_s: float = 300.0  # --forget-after: a live vehicle silent this long is dropped
    stream_rate: float = 50.0
    status_every: float = 5.0
    signing_key: str | None = None  # a key file (never the key itself)
    signed_only: bool = False
    zenoh: ZenohOptions = field(default_factory=ZenohOptions)
    settings: PipelineSettings = field(default_factory=PipelineSettings)
    sim: SimConfig = field(default_factory=SimConfig)


def check_http(opts: RunOptions) -> None:
    """Refuse to serve beyond this machine without a token, unless told ``--insecure``."""
    host = opts.http[0]
    if not is_loopback(host) and opts.token is None and not opts.insecure:
        raise SourceError(
            f"--http {host}:{opts.http[1]} serves beyond this machine: give --token TOKEN "
            "(or MAVKIN_TOKEN), or --insecure to serve without one"
        )


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise SourceError(
            f"cannot serve HTTP on {host}:{port}: {exc.strerror or exc} (choose another --http)"
        ) from None
    sock.listen(128)
    sock.setblocking(False)
    return sock


class LocalActions:
    """The web outlet's actions on this process's pipelines (on the loop)."""

    def __init__(self, session: Session, control: ReplayControl | None = None) -> None:
        self.session = session
        self.control = control  # a log replayed: its controls

    async def replay(self, command: str, value: float | None) -> dict:
        if self.control is None:
            raise ActionError(409, "not a replay: the controls are for a log (mavkin run LOG)")
        try:
            return self.control.command(command, value)
        except ReplayError as exc:
            raise ActionError(422, str(exc)) from None

    def _pipe(self, sysid: int):
        p = self.session.hub.vehicles.get(sysid)
        if p is None:
            raise ActionError(404, f"no vehicle with sysid {sysid}")
        return p

    async def realign(self, sysid: int) -> str:
        return self._pipe(sysid).realign()

    async def gps_outage(self, sysid: int, seconds: float) -> str:
        return self._pipe(sysid).gps_outage(seconds)

    async def run(self, sysid: int, name: str, params: dict) -> str:
        """For zenoh's action queryable: ``name`` is realign or gps-outage."""
        if name == "realign":
            return await self.realign(sysid)
        if name == "gps-outage":
            try:
                seconds = float(params.get("seconds", 30))
            except ValueError:
                raise ActionError(
                    422, f"seconds must be a number, got {params.get('seconds')!r}"
                ) from None
            if not 0 < seconds <= 600:
                raise ActionError(422, f"seconds must be in (0, 600], got {seconds:g}")
            return await self.gps_outage(sysid, seconds)
        raise ActionError(404, f"no action {name!r}: realign or gps-outage")


def _say(text: str) -> None:
    print(f"mavkin: {text}", file=sys.stderr, flush=True)


async def run_service(opts: RunOptions) -> int:
    """Run until the source ends (then keep serving) or SIGINT/SIGTERM; returns the exit code."""

    check_http(opts)
    if opts.tiles is not None and not os.path.isdir(opts.tiles):
        raise SourceError(
            f"--tiles {opts.tiles!r} is not a folder: give the folder that holds the map "
            "tiles as Z/X/Y.png"
        )
    viewer = opts.source == "zenoh"
    if viewer and not opts.zenoh.enabled:
        raise SourceError("'mavkin run zenoh' takes its vehicles from zenoh: drop --no-zenoh")
    if viewer and opts.duration is not None:
        raise SourceError("--duration is for the simulator, not 'zenoh': stop it with Ctrl-C")
    key = None
    if opts.signing_key:
        key = load_key(opts.signing_key)
    elif opts.signed_only:
        raise SourceError("--signed-only needs --signing-key FILE (the key to check against)")
    source = None
    if not viewer:
        # the link options only matter (and are only used) when SOURCE is a live link
        source = open_source(
            opts.source, speed=opts.speed, sim_config=opts.sim, duration=opts.duration,
            gcs_sysid=opts.gcs_sysid, imu_rate=opts.stream_rate, out=tuple(opts.out),
            passive=opts.passive, signed_only=opts.signed_only,
            **({"signing_key": key} if key is not None else {}),
        )  # fmt: skip
        for flag, given in (("--out", opts.out), ("--passive", opts.passive)):
            if given and not source.live:
                raise SourceError(
                    f"{flag} is for a live link; {opts.source!r} is not one (give a "
                    "connection string such as udpin:0.0.0.0:14550 or tcp:127.0.0.1:5760)"
                )
    elif opts.out or opts.passive:
        raise SourceError("--out and --passive are for a live link, not 'zenoh'")
    sock = _bind(*opts.http)
    loop = asyncio.get_running_loop()
    store = VehicleStore()
    zsession = open_session(opts.zenoh) if opts.zenoh.enabled else None
    session = publisher = consumer = recorder = None
    actions = control = None
    if source is not None:
        settings = opts.settings
        if zsession is not None:
            settings.publish_rate_hz = opts.zenoh.rate_hz
        if not source.live and source.name != "sim":  # a log, replayed at --speed
            control = ReplayControl(opts.speed)
            settings.replay = control.said
        session = Session(
            settings, signed_only=key if opts.signed_only else None,
            max_vehicles=opts.max_vehicles, forget_after_s=opts.forget_after_s or None,
        )  # fmt: skip
        if hasattr(source, "wanted"):  # a live link: status names the streams that lack
            session.ingestor.wanted = lambda ap: source.wanted(ap, truth=False)
        session.hub.subscribe(store.subscriber())
        actions = LocalActions(session, control)
        if opts.record:
            recorder = TlogWriter(opts.record, on_fail=_say)
            # SETUP_SIGNING carries a key: it never goes into a recording
            session.subscribe_frames(
                lambda frame, t_host: (
                    recorder.write(t_host, frame.raw) if strip_setup_signing(frame) else None
                )
            )
        if zsession is not None:
            from mavkin.outlets.zenoh.publisher import ZenohPublisher

            publisher = ZenohPublisher(
                zsession, opts.zenoh.prefix, actions=actions.run, loop=loop, token=opts.token
            )
            session.hub.subscribe(publisher)
    else:
        from mavkin.outlets.zenoh.consumer import ZenohActions, ZenohVehicles

        consumer = ZenohVehicles(zsession, store, loop, opts.zenoh.prefix)
        actions = ZenohActions(zsession, opts.zenoh.prefix, token=opts.token)

    web_proc = None  # the web outlet's own process, with --web-process

    def health() -> dict:
        out: dict = {}
        if session is not None:
            ing = session.ingestor
            out["ingest"] = {
                "queue": session.queue_report(),
                "framing": ing.framer.stats.as_dict(),
                **ing.stats.as_dict(),
                "subscriber_errors": dict(session.hub.subscriber_errors),
                "max_vehicles": session.hub.max_vehicles,
                # events of vehicles past --max-vehicles, dropped, by sysid
                "vehicles_refused": {str(k): n for k, n in session.hub.refused.items()},
            }
        if publisher is not None:
            out["zenoh"] = {"publisher": publisher.stats()}
        elif consumer is not None:
            out["zenoh"] = {"consumer": consumer.stats()}
        if zsession is not None:
            out["zenoh"]["session"] = connectivity(zsession)  # routers 0: the router is gone
        if web_proc is not None:
            out["web_process"] = web_proc.stats()
        if recorder is not None:
            out["recording"] = recorder.stats()
        if getattr(source, "endpoints", None):
            out["forwarding"] = source.forward_stats()
        if control is not None:
            out["replay"] = control.report()
        if hasattr(source, "requests_report"):  # a live link of ours
            out["ingest"]["streams"] = source.requests_report()
            peer = source.peer_report()
            if peer is not None:
                out["ingest"]["link"] = peer
        return out

    name = "zenoh" if viewer else source.name
    # a log (not the simulator, whose host times are now): replayed at --speed
    replay = None
    if source is not None and not source.live and source.name != "sim":
        replay = {"speed": opts.speed}
    server = None
    if opts.web_process:
        from mavkin.outlets.web.process import WebConfig, WebProcess

        config = WebConfig(
            source=name, token=opts.token, cors=list(opts.cors),
            ws_compression=opts.ws_compression, actions=actions is not None,
            hosts=allowed_hosts(opts.http[0], opts.allow_hosts), replay=replay,
            tiles=opts.tiles,
        )  # fmt: skip
        web_proc = WebProcess(store, sock, config, actions=actions, health=health, say=_say)
        try:
            web_proc.start()
        except OSError as exc:
            raise SourceError(f"cannot start the web process (--web-process): {exc}") from None
        web = asyncio.create_task(web_proc.run())
    else:
        ctx = WebContext(
            store=store, source=name, actions=actions, health=health, token=opts.token,
            replay=replay, tiles=opts.tiles,
        )  # fmt: skip
        app = create_app(ctx, cors=opts.cors, hosts=allowed_hosts(opts.http[0], opts.allow_hosts))
        server = web_server(app, ws_compression=opts.ws_compression)
        web = asyncio.create_task(server.serve(sockets=[sock]))
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, stop.set)
    host, port = opts.http
    shown = f"[{host}]" if ":" in host else host
    _say(f"source {name}; dashboard http://{shown}:{port}/ (Ctrl-C to stop)")
    if zsession is not None:
        z = opts.zenoh
        _say(
            f"zenoh {z.mode} under '{z.prefix}/'" + (f", connect {z.connect}" if z.connect else "")
        )
    status = asyncio.create_task(_status_lines(store, opts.status_every))
    rc = 0
    try:
        if source is not None:
            await _pump(session, source, opts, stop, control)
        else:
            n = await consumer.fetch_state()
            _say(f"{n} vehicle(s) on zenoh so far")
            await stop.wait()
    except OSError as exc:
        _say(str(exc))
        rc = 1
    finally:
        status.cancel()
        if server is not None:
            server.should_exit = True
            with contextlib.suppress(Exception):
                await asyncio.wait_for(web, 5.0)
        else:
            web.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await web
            web_proc.close()
        if publisher is not None:
            publisher.close()
        if consumer is not None:
            consumer.close()
        if zsession is not None:
            zsession.close()
        if recorder is not None:
            recorder.close()
            if recorder.failed is None:
                _say(f"recorded {recorder.frames} frames to {recorder.path}")
        sock.close()
    return rc


async def _pump(
    session: Session, source, opts: RunOptions, stop: asyncio.Event, control: ReplayControl | None
) -> None:
    """The source until it ends or ``stop``; a log with ``control`` paused, paced and
    sought by it, read again from its start for a seek back, and served after its end
    until ``stop``."""
    bar = None
    if not source.live and source.progress() is not None:
        from mavkin.commands.progress import ProgressBar

        bar = ProgressBar(1.0, f"replay {opts.source}")  # draws only on a terminal

    def progress() -> None:
        p = src.progress()
        if bar is not None and p is not None:
            bar.total = max(p[1], 1.0)
            bar.update(p[0])

    src = source
    if control is None:
        await session.pump(src, speed=opts.speed, stop=stop, on_progress=progress)
        if bar is not None:
            bar.close()
        if not stop.is_set() and not src.live:
            _say("end of log; still serving the last state (Ctrl-C to stop)")
            await stop.wait()
        return

    def reopen():
        nonlocal src
        src = _open_log(opts)
        return src

    def ended() -> None:
        _say("end of log; still serving the last state, or seek in it (Ctrl-C to stop)")

    await session.replay(src, reopen, control, stop, on_progress=progress, on_end=ended)
    if bar is not None:
        bar.close()


def _open_log(opts: RunOptions):
    """The log of ``opts.source`` opened again (a seek back reads it from its start)."""
    return open_source(opts.source, speed=opts.speed, sim_config=opts.sim,
                       duration=opts.duration)  # fmt: skip


async def _status_lines(store: VehicleStore, every: float) -> None:
    if every <= 0:
        return
    while True:
        await asyncio.sleep(every)
        for sysid, v in sorted(store.vehicles.items()):
            st = v.latest.get("status") or {}
            e = (st.get("metrics") or {}).get("vs_autopilot")
            err = (
                f"ours-autopilot RMS roll {e['roll_rms_deg']:.2f} pitch {e['pitch_rms_deg']:.2f} "
                f"yaw {e['yaw_rms_deg']:.2f} deg"
                if e
                else "no comparison yet"
            )
            rate = st.get("imu_rate_hz") or 0.0
            link = "online" if v.online else "OFFLINE"
            print(
                f"[{time.strftime('%H:%M:%S')}] vehicle {sysid} {link}: IMU {rate:.0f} Hz, {err}, "
                f"alerts {len(v.active_alerts)}",
                file=sys.stderr,
                flush=True,
            )
