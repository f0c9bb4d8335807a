"""The ``mavkin`` command line (see ``mavkin --help``)."""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import sys

from mavkin import __version__
from mavkin.commands.options import (
    add_estimator_options,
    add_link_options,
    add_sim_options,
    add_web_options,
    add_zenoh_options,
    outage,
    positive,
    zenoh_options,
)
from mavkin.commands.tuning import tune_gc

EPILOG_RUN = """SOURCE is 'sim' (default; 'sim:SCENARIO' picks a scenario), a pymavlink
connection string (udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:127.0.0.1:5760,
tcpin:0.0.0.0:5760, /dev/ttyACM0,115200), a log file (.tlog, .bin, .ulg)
replayed at --speed (0 = as fast as possible), or 'zenoh': no source of its
own, the vehicles of every mavkin ingest node on the zenoh network.

The estimates are published on zenoh under PREFIX/vehicle/SYSID/... (see
'mavkin listen'); the HTTP API and dashboard serve 127.0.0.1:8000."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mavkin",
        description="MAVLink ground-station service for attitude monitoring and dead reckoning.",
    )
    parser.add_argument("--version", action="version", version=f"mavkin {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log more (to stderr)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run the service on a source",
        description="Ingest a source, run our own estimators, report.",
        epilog=EPILOG_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("source", nargs="?", default="sim", metavar="SOURCE")
    add_web_options(run)
    run.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="replay speed of logs and the simulator (0 = as fast as possible)",
    )
    run.add_argument("--record", metavar="FILE.tlog", help="write every frame received to a tlog")
    run.add_argument(
        "--duration",
        type=positive,
        metavar="S",
        help="the simulator only: stop after S simulated seconds, and exit",
    )
    add_link_options(run)
    run.add_argument(
        "--status-every",
        type=float,
        default=5.0,
        metavar="S",
        help="print a status line every S seconds (0: never)",
    )
    add_zenoh_options(run)
    add_estimator_options(run)
    add_sim_options(run)

    listen = sub.add_parser(
        "listen",
        help="print what mavkin publishes on zenoh",
        description="Subscribe to mavkin's zenoh keys and print each sample (Ctrl-C to stop).",
    )
    listen.add_argument(
        "keyexpr",
        nargs="?",
        metavar="KEYEXPR",
        help="zenoh key expression (default PREFIX/**, e.g. mavkin/vehicle/1/estimate/*)",
    )
    listen.add_argument("--json", action="store_true", help="one JSON object a line")
    listen.add_argument("--count", type=int, metavar="N", help="stop after N samples")
    listen.add_argument("--duration", type=positive, metavar="S", help="stop after S seconds")
    add_zenoh_options(listen, publishing=False)

    an = sub.add_parser(
        "analyze",
        help="score a log: ours vs the autopilot vs truth, dead reckoning vs GPS",
        description="Analyse a whole log (.tlog, .bin, .ulg) as fast as possible.",
    )
    an.add_argument(
        "file", metavar="FILE", nargs="+", help="logs (.tlog, .bin, .ulg) or folders of logs"
    )
    an.add_argument(
        "--series",
        metavar="FILE.csv",
        help="write ours, the autopilot's and truth at each sample (vehicle time, rad) as CSV",
    )
    an.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="worker processes (default: the core count): with several logs, logs at once; "
        "with one, 2 or more read and ingest it in a second process beside the analysis",
    )
    an.add_argument(
        "--dask",
        metavar="SCHEDULER",
        help="send the work to a Dask cluster, e.g. tcp://HOST:8786 (pip install 'mavkin[fleet]')",
    )
    an.add_argument(
        "--dask-send",
        action="store_true",
        help="with --dask: send each log's bytes (the workers do not share the paths)",
    )
    an.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    an.add_argument(
        "--report", metavar="FILE.html", help="write a self-contained HTML report with plots"
    )
    an.add_argument(
        "--gps-outage",
        type=outage,
        metavar="START:SECONDS",
        help="hide GPS from the estimators in this window and score the dead reckoning at its end",
    )
    an.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_estimator_options(an)

    sim = sub.add_parser(
        "sim",
        help="run the built-in simulator into a tlog or as a live MAVLink endpoint",
        description="The built-in simulator: deterministic scenarios with ArduPilot-like MAVLink and SIM_STATE truth.",
    )
    where = sim.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="FILE.tlog", help="write a tlog")
    where.add_argument(
        "--serve",
        metavar="URL",
        help="play live to a link, e.g. udpout:127.0.0.1:14550 or tcpin:0.0.0.0:5760",
    )
    sim.add_argument(
        "--duration",
        type=positive,
        metavar="S",
        help="seconds to simulate (default: 120 with --out, for ever with --serve)",
    )
    sim.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="with --serve: 1 = real time, 0 = as fast as possible",
    )
    sim.add_argument(
        "--vehicles",
        type=int,
        default=1,
        metavar="N",
        help="N simulated vehicles on one link (sysids SYSID..SYSID+N-1, seeds SEED..SEED+N-1)",
    )
    sim.add_argument(
        "--reboot-at", type=positive, metavar="S", help="simulate an autopilot reboot at this time"
    )
    add_sim_options(sim)
    return parser


def _pipeline_settings(args):
    from mavkin.vehicle.divergence import AlertSettings
    from mavkin.vehicle.pipeline import PipelineSettings

    return PipelineSettings(
        align=args.align,
        estimator=args.estimator,
        declination_deg=args.declination,
        alerts=AlertSettings(
            roll_deg=args.alert_roll_pitch,
            pitch_deg=args.alert_roll_pitch,
            yaw_deg=args.alert_yaw,
            hold_s=args.alert_hold,
            sigma_scale=args.alert_sigmas,
        ),
        gps_outage=getattr(args, "gps_outage", None),
    )


def _sim_config(args):
    from mavkin.sim import SimConfig
    from mavkin.sim.sensors import ImuErrors

    heavy = getattr(args, "vibration", "none") == "heavy"
    return SimConfig(
        imu_errors=ImuErrors.heavy_vibration() if heavy else ImuErrors(),
        scenario=args.scenario,
        seed=args.seed,
        imu_rate=args.imu_rate,
        imu_message=args.imu_message,
        sysid=args.sysid,
        reboot_at=getattr(args, "reboot_at", None),
        faults=tuple(getattr(args, "fault", None) or ()),
        truth=getattr(args, "telemetry", "sitl") == "sitl",
        attitude_quaternion=getattr(args, "telemetry", "sitl") == "sitl",
        imus=getattr(args, "imus", 1),
    )


def write_series(path: str, pipes: dict) -> None:
    """``--series``: one CSV (several vehicles: one per vehicle, ``NAME-SYSID.csv``)."""
    import csv

    from mavkin.vehicle.series import SERIES_COLUMNS, series_rows

    recorded = {s: p for s, p in sorted(pipes.items()) if p.series is not None}
    stem, ext = os.path.splitext(path)
    for sysid, pipe in recorded.items():
        out = path if len(recorded) == 1 else f"{stem}-{sysid}{ext or '.csv'}"
        with open(out, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(SERIES_COLUMNS)
            n = 0
            # ours only where it means something (analyze's attitude scores are null else)
            for row in series_rows(pipe.series, own=pipe.attitude_validity() is None):
                w.writerow(["" if v is None else repr(v) for v in row])
                n += 1
        print(f"series of vehicle {sysid} ({n} rows) written to {out}", file=sys.stderr)


def _dump(obj) -> None:
    json.dump(obj, sys.stdout, allow_nan=False, default=_json_default)
    sys.stdout.write("\n")


def cmd_analyze(args) -> int:
    from mavkin.commands.analyze import analyze, format_table
    from mavkin.commands.fleet import expand, main_many

    tune_gc()

    settings = _pipeline_settings(args)
    paths = expand(args.file)
    if len(paths) > 1 or os.path.isdir(args.file[0]) or args.dask:
        return main_many(args, settings, paths, _dump)
    report = analyze(
        paths[0],
        settings=settings,
        progress=not args.no_progress,
        keep_pipelines=bool(args.report or args.series),
        jobs=args.jobs or os.cpu_count() or 1,
    )
    pipes = report.pop("_pipelines", {})
    if args.series:
        write_series(args.series, pipes)
    if args.report:
        from mavkin.outlets.report import html_report

        page = html_report(report, pipes)  # made first: a failure leaves no empty file
        with open(args.report, "w", encoding="utf-8") as f:
            f.write(page)
        print(f"report written to {args.report}", file=sys.stderr)
    if args.json:
        _dump(report)
    else:
        print(format_table(report))
    return 0


def _json_default(o):
    if isinstance(o, tuple | set):
        return list(o)
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def cmd_sim(args) -> int:
    from mavkin.sim import Simulator
    from mavkin.sim.serve import merged_frames
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    if not 1 <= args.vehicles <= 256 - args.sysid:
        from mavkin.sources import SourceError

        raise SourceError(f"--vehicles must be 1..{256 - args.sysid} (sysids from {args.sysid})")
    sims = []
    for i in range(args.vehicles):
        cfg = _sim_config(args)
        cfg.sysid, cfg.seed = args.sysid + i, args.seed + i
        sims.append(Simulator(cfg))
    if args.out:
        duration = args.duration or 120.0
        writer = TlogWriter(args.out)
        from mavkin.commands.progress import ProgressBar

        bar = ProgressBar(duration, f"sim {args.scenario}")
        try:
            for t, raw in merged_frames(sims, duration, block=10.0):
                writer.write(EPOCH0 + t, raw)
                bar.update(t)
        finally:
            writer.close()
            bar.close()
        print(
            f"wrote {writer.frames} frames ({duration:g} s of {args.scenario}) to {args.out}",
            file=sys.stderr,
        )
        return 0
    from mavkin.sim.serve import serve

    return serve(sims, args.serve, duration=args.duration, speed=args.speed)


def cmd_run(args) -> int:
    from mavkin.commands.run import RunOptions, run_service

    opts = RunOptions(
        source=args.source, http=args.http, token=args.token or None, insecure=args.insecure,
        cors=list(args.cors), allow_hosts=list(args.allow_host), ws_compression=args.ws_compression, web_process=args.web_process, tiles=args.tiles, speed=args.speed, record=args.record, duration=args.duration,
        gcs_sysid=args.gcs_sysid, stream_rate=args.stream_rate, status_every=args.status_every,
        out=list(args.out), passive=args.passive, max_vehicles=args.max_vehicles,
        forget_after_s=args.forget_after,
        signing_key=args.signing_key, signed_only=args.signed_only,
        zenoh=zenoh_options(args), settings=_pipeline_settings(args), sim=_sim_config(args),
    )  # fmt: skip
    tune_gc()
    return asyncio.run(run_service(opts))


def cmd_listen(args) -> int:
    from mavkin.commands.listen import listen

    return listen(
        zenoh_options(args), args.keyexpr, as_json=args.json, count=args.count,
        duration=args.duration,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if args.command is None:
        args = parser.parse_args(["run", *(argv or sys.argv[1:])])
    from mavkin.mavlink.signing import SigningKeyError
    from mavkin.outlets.zenoh.options import ZenohConfigError
    from mavkin.sources import SourceError
    from mavkin.split import IngestionProcessError
    from mavkin.transport import TransportError

    try:
        if args.command == "analyze":
            return cmd_analyze(args)
        if args.command == "sim":
            return cmd_sim(args)
        if args.command == "listen":
            return cmd_listen(args)
        return cmd_run(args)
    except (SourceError, TransportError, ZenohConfigError, SigningKeyError) as exc:
        print(f"mavkin: {exc}", file=sys.stderr)
        return 2
    except IngestionProcessError as exc:
        print(f"mavkin: {exc}; --jobs 1 analyses the log in one process", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        os._exit(0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
