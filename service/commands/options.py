"""The commands' options, a group a concern (zenoh, estimation, simulator, web), with
validators that explain a bad value."""

from __future__ import annotations

import argparse
import math
import os


def add_zenoh_options(p: argparse.ArgumentParser, publishing: bool = True) -> None:
    g = p.add_argument_group("zenoh")
    g.add_argument(
        "--zenoh-mode",
        choices=("peer", "client", "router"),
        default="peer",
        help="zenoh session mode (default peer). Told nothing else, every mode stays on "
        "this machine: a peer or router listens on tcp/127.0.0.1:7447 (a peer that finds "
        "it taken, by a router or another mavkin, connects to it instead), a client "
        "connects there, and nobody scouts by multicast",
    )
    g.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--zenoh-listen",
        action="append",
        default=[],
        metavar="EP",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 for the LAN (repeatable; "
        "default tcp/127.0.0.1:7447)",
    )
    g.add_argument(
        "--zenoh-prefix", default="mavkin", metavar="PREFIX", help="key prefix (default mavkin)"
    )
    g.add_argument(
        "--zenoh-config",
        metavar="FILE.json5",
        help="a zenoh config file, passed to zenoh as is (TLS, access control, ...)",
    )
    g.add_argument(
        "--zenoh-scouting",
        choices=("on", "off"),
        help="multicast scouting, to find and be found by zenoh nodes on the LAN (default "
        "off; with it, give a --zenoh-listen others can reach)",
    )
    if publishing:
        g.add_argument(
            "--zenoh-rate",
            type=rate,
            default=50.0,
            metavar="HZ",
            help="estimate/autopilot/error/truth keys per second (default 50; 0 = every IMU sample)",
        )
        g.add_argument("--no-zenoh", action="store_true", help="do not publish on zenoh")


def rate(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a rate in Hz, got {text!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be >= 0 Hz, got {text!r}")
    return v


def zenoh_options(args):
    from mavkin.outlets.zenoh.options import ZenohOptions

    scouting = getattr(args, "zenoh_scouting", None)
    return ZenohOptions(
        enabled=not getattr(args, "no_zenoh", False),
        mode=args.zenoh_mode,
        connect=list(args.zenoh_connect),
        listen=list(args.zenoh_listen),
        prefix=args.zenoh_prefix,
        rate_hz=getattr(args, "zenoh_rate", 50.0),
        config_file=args.zenoh_config,
        scouting=None if scouting is None else scouting == "on",
    )


def hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def outage(text: str) -> tuple[float, float]:
    try:
        a, b = text.split(":")
        start, secs = float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:SECONDS (e.g. 120:30), got {text!r}"
        ) from None
    if secs <= 0 or start < 0:
        raise argparse.ArgumentTypeError("START must be >= 0 and SECONDS > 0")
    return start, secs


def sysid(text: str) -> int:
    if not text.isdigit() or not 0 < int(text) < 255:
        raise argparse.ArgumentTypeError(f"a MAVLink system id is 1-254, got {text!r}")
    return int(text)


def seconds_or_never(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not (v >= 0 and v < 1e9):
        raise argparse.ArgumentTypeError(f"a time in seconds (0: never), got {text!r}")
    return v


def vehicle_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 255:
        raise argparse.ArgumentTypeError(f"a number of vehicles is 1-255, got {text!r}")
    return n


def non_negative(text: str) -> float:
    v = float(text)
    if not v >= 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return v


def positive(text: str) -> float:
    v = float(text)
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def add_link_options(p: argparse.ArgumentParser) -> None:
    """``mavkin run``'s options of a live link: signing, who mavkin is on it, what it
    asks, forwards and follows."""
    g = p.add_argument_group("live link")
    g.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, 64 hex digits or a passphrase): sign what we send",
    )
    g.add_argument(
        "--signed-only",
        action="store_true",
        help="with --signing-key: drop (and count) frames not signed with it, or replayed",
    )
    g.add_argument(
        "--gcs-sysid", type=int, default=255, help="our MAVLink system id on links (default 255)"
    )
    g.add_argument(
        "--max-vehicles",
        type=vehicle_count,
        default=32,
        metavar="N",
        help="follow at most N vehicles (default 32): the events of more are dropped and "
        "counted (/api/health ingest.vehicles_refused), so that a sender making up system "
        "ids cannot make mavkin's memory grow past N vehicles' worth",
    )
    g.add_argument(
        "--forget-after",
        type=seconds_or_never,
        default=300.0,
        metavar="S",
        help="a vehicle that sends nothing for S seconds (default 300; 0: never) is no "
        "longer followed: its history and estimators are freed and its slot of "
        "--max-vehicles is free again; its flight summary and metrics are kept "
        "(/api/vehicles/forgotten), and it starts afresh if it talks again",
    )
    g.add_argument(
        "--passive",
        action="store_true",
        help="send the vehicle nothing of ours (no heartbeat, no stream requests, no "
        "commands), for a link another ground station owns; status then names the "
        "streams that do not come at the rate mavkin would ask (link_stats.streams_lacking)",
    )
    g.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="forward the vehicle's link to ENDPOINT and back, byte for byte, for another "
        "ground station (repeatable): udpout:HOST:PORT (QGroundControl listens on "
        "udpout:127.0.0.1:14550), udpin:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a "
        "serial device",
    )
    g.add_argument(
        "--stream-rate",
        type=positive,
        default=50.0,
        metavar="HZ",
        help="IMU and attitude rate asked of the autopilot (default 50)",
    )


def add_estimator_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("estimation")
    g.add_argument(
        "--align",
        choices=("sensors", "autopilot"),
        default="sensors",
        help="initial attitude from accelerometer+magnetometer (default) or the autopilot's first ATTITUDE",
    )
    g.add_argument(
        "--estimator",
        choices=("eskf", "complementary"),
        default="eskf",
        help="our estimator: the error-state Kalman filter (default) or the complementary filter",
    )
    g.add_argument(
        "--declination",
        type=float,
        metavar="DEG",
        help="magnetic declination; default: the world magnetic model at the first GPS fix (without GPS, learnt from the autopilot's heading over 10 s)",
    )
    g.add_argument(
        "--alert-roll-pitch",
        type=positive,
        default=5.0,
        metavar="DEG",
        help="divergence threshold (default 5)",
    )
    g.add_argument(
        "--alert-yaw",
        type=positive,
        default=15.0,
        metavar="DEG",
        help="divergence threshold (default 15)",
    )
    g.add_argument(
        "--alert-hold",
        type=positive,
        default=2.0,
        metavar="S",
        help="seconds above threshold before an alert (default 2)",
    )
    g.add_argument(
        "--alert-sigmas",
        type=non_negative,
        default=3.0,
        metavar="N",
        help="a divergence alert needs the difference beyond N sigmas of what our estimator "
        "and the autopilot's EKF believe of themselves, as well as beyond the fixed "
        "threshold (default 3; 0: the fixed threshold alone)",
    )


def fault(text: str):
    from mavkin.sim.faults import parse_fault

    try:
        return parse_fault(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_sim_options(p: argparse.ArgumentParser) -> None:
    from mavkin.sim import SCENARIOS

    g = p.add_argument_group("simulator")
    g.add_argument(
        "--scenario",
        choices=sorted(SCENARIOS),
        default="square",
        help="trajectory (default square)",
    )
    g.add_argument(
        "--seed", type=int, default=0, help="random seed: same seed, same bytes (default 0)"
    )
    g.add_argument(
        "--imu-rate", type=positive, default=50.0, metavar="HZ", help="IMU rate (default 50)"
    )
    g.add_argument("--imu-message", choices=("RAW_IMU", "HIGHRES_IMU"), default="RAW_IMU")
    g.add_argument(
        "--vibration",
        choices=("none", "heavy"),
        default="none",
        help="heavy: a badly mounted flight controller (about 2 m/s^2 and 5 deg/s RMS of "
        "noise, half from the motors at 80 Hz, aliased into the samples; clipping at 16 g)",
    )
    g.add_argument(
        "--fault",
        type=fault,
        action="append",
        default=[],
        metavar="KIND@START:SECONDS",
        help="inject a fault from START for SECONDS (s of simulation; repeatable). KIND: "
        "vibration (the EKF is pulled off and switches lanes), gps-glitch (the position "
        "jumps 40 m), compass (a magnetic disturbance), imu-stuck (the IMU repeats itself), "
        "accel (the first IMU's accelerometer reads 1.6 m/s^2 too much on every axis)",
    )
    g.add_argument(
        "--imus",
        type=int,
        choices=(1, 2),
        default=1,
        help="2: a second IMU, sent as SCALED_IMU2 at 50 Hz with errors of its own; the "
        "accel and imu-stuck faults leave it alone (default 1)",
    )
    g.add_argument(
        "--telemetry",
        choices=("sitl", "vehicle"),
        default="sitl",
        help="sitl: what ArduPilot SITL sends, SIM_STATE truth and ATTITUDE_QUATERNION "
        "included (default); vehicle: what a real vehicle's link carries (no truth, "
        "ATTITUDE without ATTITUDE_QUATERNION)",
    )
    g.add_argument(
        "--sysid",
        type=sysid,
        default=1,
        help="MAVLink system id of the simulated vehicle (default 1)",
    )


def add_web_options(p: argparse.ArgumentParser) -> None:
    """``mavkin run``'s HTTP server: where, who may use it, and its websocket."""
    g = p.add_argument_group("web (REST, websocket, dashboard)")
    g.add_argument(
        "--http",
        type=hostport,
        default=("127.0.0.1", 8000),
        metavar="HOST:PORT",
        help="HTTP server (default 127.0.0.1:8000)",
    )
    g.add_argument(
        "--token",
        default=os.environ.get("MAVKIN_TOKEN"),
        metavar="T",
        help="require 'Authorization: Bearer T' (websocket: ?token=T); default $MAVKIN_TOKEN",
    )
    g.add_argument(
        "--insecure",
        action="store_true",
        help="allow a non-loopback --http without a token",
    )
    g.add_argument(
        "--no-ws-compression",
        dest="ws_compression",
        action="store_false",
        help="send websocket frames uncompressed: less CPU a dashboard, more bytes on the wire "
        "(many dashboards on a LAN; default: per-message deflate, for thin links)",
    )
    g.add_argument(
        "--web-process",
        action="store_true",
        help="serve the web API and dashboard from a second process fed from this one's "
        "store up to 60 times a second: many dashboards then cost ingestion only those "
        "updates (a second core; default: one process)",
    )
    g.add_argument(
        "--tiles",
        metavar="DIR",
        help="map tiles for the dead-reckoning map from this folder, as any tile downloader "
        "writes them (DIR/Z/X/Y.png, web-Mercator); nothing is ever fetched from the internet",
    )
    g.add_argument(
        "--cors",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="allow this web origin to call the API from a browser (repeatable; default none)",
    )
    g.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name this service may be reached by besides its --http address (repeatable; "
        "a request with another Host header is refused, as a DNS-rebinding page's is)",
    )
