"""The live service: a source, ingestion, the hub, recording and the HTTP API on one loop."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
import time

from mavkin.outlets.web.app import create_app
from mavkin.session import Session
from mavkin.sources import open_source
from mavkin.sources.tlog import TlogWriter


async def run_service(args, settings, sim_config) -> int:
    import uvicorn

    # the link options only matter (and are only used) when SOURCE is a live link
    source = open_source(
        args.source,
        speed=args.speed,
        sim_config=sim_config,
        duration=args.duration,
        gcs_sysid=args.gcs_sysid,
        imu_rate=args.stream_rate,
    )
    session = Session(settings)
    hub = session.hub
    recorder = None
    if args.record:
        recorder = TlogWriter(args.record)
        session.subscribe_frames(lambda frame, t_host: recorder.write(t_host, frame.raw))
    host, port = args.http
    app = create_app(hub, source_name=getattr(source, "name", args.source))
    server = uvicorn.Server(
        uvicorn.Config(app, host=host, port=port, log_level="warning", lifespan="off")
    )
    server.install_signal_handlers = lambda: None  # we own SIGINT/SIGTERM
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, stop.set)
    web = asyncio.create_task(server.serve())
    await asyncio.sleep(0)
    print(
        f"mavkin: source {source.name}; dashboard http://{host}:{port}/ (Ctrl-C to stop)",
        file=sys.stderr,
        flush=True,
    )

    async def status_lines():
        if args.status_every <= 0:
            return
        while True:
            await asyncio.sleep(args.status_every)
            for sysid, p in sorted(hub.vehicles.items()):
                e = p.vs_autopilot.own.summary()
                err = (
                    f"ours-autopilot RMS roll {e['roll_rms_deg']:.2f} pitch {e['pitch_rms_deg']:.2f} yaw {e['yaw_rms_deg']:.2f} deg"
                    if e
                    else "no comparison yet"
                )
                print(
                    f"[{time.strftime('%H:%M:%S')}] vehicle {sysid}: IMU {p.imu_rate_hz:.0f} Hz, {err}, alerts {len(p.alerts.active)}",
                    file=sys.stderr,
                    flush=True,
                )

    status = asyncio.create_task(status_lines())
    bar = None
    if not source.live and source.progress() is not None:
        from mavkin.commands.progress import ProgressBar

        bar = ProgressBar(1.0, f"replay {args.source}")  # draws only on a terminal

    def progress() -> None:
        p = source.progress()
        if bar is not None and p is not None:
            bar.total = max(p[1], 1.0)
            bar.update(p[0])

    rc = 0
    try:
        await session.pump(source, speed=args.speed, stop=stop, on_progress=progress)
        if bar is not None:
            bar.close()
        if not stop.is_set() and not source.live:
            print(
                "mavkin: end of log; still serving the last state (Ctrl-C to stop)",
                file=sys.stderr,
                flush=True,
            )
            await stop.wait()
    except OSError as exc:
        print(f"mavkin: {exc}", file=sys.stderr)
        rc = 1
    finally:
        status.cancel()
        server.should_exit = True
        with contextlib.suppress(Exception):
            await asyncio.wait_for(web, 5.0)
        if recorder is not None:
            recorder.close()
            print(f"mavkin: recorded {recorder.frames} frames to {recorder.path}", file=sys.stderr)
    return rc
