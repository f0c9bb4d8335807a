"""``mavkin analyze``: score a whole log as fast as possible.

Runs the log through the same ingestion and per-vehicle pipeline as the live
service and returns the JSON object of docs/api.md ("analyze JSON").
"""

from __future__ import annotations

import os
import time

from mavkin.commands.progress import ProgressBar
from mavkin.outlets.report.flight import flight_lines, health_lines
from mavkin.outlets.report.summary import bad_crc_line, odd_one_out
from mavkin.session import Session
from mavkin.sources import SourceError, check_log_file, open_source
from mavkin.split import can_split, run_split
from mavkin.vehicle.pipeline import PipelineSettings
from mavkin.vehicle.scores import COMPARISONS, vehicle_report


def analyze(
    path: str,
    *,
    settings: PipelineSettings | None = None,
    progress: bool = True,
    keep_pipelines: bool = False,
    batch: bool = True,
    jobs: int = 1,
) -> dict:
    """Analyse the log at ``path``; raises SourceError for an unreadable input.

    ``batch`` False runs the live service's streaming statistics instead of the deferred
    ones (the same numbers, slower: tests/test_batch.py compares them). ``jobs`` >= 2
    reads and ingests the log in a second process, where the machine has two cores and
    the source's reading is worth it (:mod:`mavkin.split`: the same result, sooner;
    ``mavkin analyze`` does by default); 1 does everything in this one."""
    check_log_file(path)  # a FIFO, a device, a dangling link: each named for what it is
    source = open_source(path)
    if source.live:
        raise SourceError(f"{path!r} is not a log file (.tlog, .bin, .ulg)")
    base = settings or PipelineSettings()
    base.record = keep_pipelines  # the series are read only through the pipelines
    base.batch = batch
    session = Session(base)
    ingestor, hub = session.ingestor, session.hub
    bar = ProgressBar(1.0, f"analyze {os.path.basename(path)}") if progress else None

    def show(done: float, total: float) -> None:
        if bar is not None:
            bar.total = max(total, 1.0)
            bar.update(done)

    def tick() -> None:
        p = source.progress()
        if p is not None:
            show(*p)

    split = jobs >= 2 and can_split() and source.splits
    reader_rss = None
    t0 = time.perf_counter()
    try:
        if split:
            source.close()  # the child opens its own
            got = run_split(path, hub, progress=show if bar is not None else None)
            # the child's ingestor is the one the pipelines' link reports read now
            session.ingestor = hub.ingest = ingestor = got.ingestor
            records, damage, reader_rss = got.records, got.damage, got.peak_rss_kb
        else:
            session.run_sync(source, progress=tick)
            records, damage = source.records(), source.damage()
    finally:
        source.close()
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    # MAVLink frames by type; for DataFlash and ULog, the records read by type
    messages = records or dict(ingestor.stats.messages.most_common())
    n_msgs = sum(messages.values())
    vehicles = []
    for sysid in sorted(ingestor.vehicles):
        clock = ingestor.vehicles[sysid]
        pipe = hub.vehicles.get(sysid)
        if pipe is None:
            continue
        vehicles.append(vehicle_report(sysid, clock, pipe))
    duration = max((hub.vehicles[v["sysid"]].session_time() for v in vehicles), default=0.0)
    out = {
        "source": os.path.basename(path),
        "duration_s": round(duration, 3),
        "messages": messages,
        "vehicles": vehicles,
        "damage": damage,  # None for a log read whole
        "framing": ingestor.framer.stats.as_dict(),
        "ingest": {
            "rejected": dict(ingestor.stats.rejected),
            "other_senders": dict(ingestor.stats.other_senders.most_common()),
            "decode_errors": dict(ingestor.stats.decode_errors),
            "superseded": dict(ingestor.stats.superseded),
            "sequence": ingestor.stats.as_dict()["sequence"],
        },
        "timing": {
            "wall_s": round(wall, 3),
            "messages_per_s": round(n_msgs / wall) if wall > 0 else None,
            "processes": 2 if split else 1,
            # the ingestion process's peak memory (the analysis's is this process's)
            "ingest_peak_rss_mb": None if reader_rss is None else round(reader_rss / 1e3, 1),
        },
    }
    if keep_pipelines:
        out["_pipelines"] = hub.vehicles
    return out


def _deg(v) -> str:
    return f"{v:>8.2f}" if v is not None else f"{'-':>8}"


def describe_damage(d: dict) -> str:
    """One line on what :meth:`Source.damage` found."""
    parts = []
    if "stopped_at" in d:
        parts.append(f"reading stopped at byte {d['stopped_at']:,} of {d['size']:,}")
    if d.get("skips"):
        parts.append(
            f"{d['skipped_bytes']:,} damaged bytes skipped in {d['skips']} place(s), "
            f"the first at byte {d['first_skip_at']:,}"
        )
    if d.get("reason"):
        parts.append(d["reason"])
    return "; ".join(parts)


# m/s^2: an axis whose bias uncertainty stayed above half the 0.2 prior was not observed
UNOBSERVED_SIGMA = 0.1


def _accel_bias_line(ab: dict | None) -> str | None:
    """The accelerometer's bias as learnt, in words; an axis whose uncertainty stayed near the
    prior was not observed (no yaw turns, no change of |f|)."""
    if not ab or ab.get("estimate_mps2") is None:
        return None
    est, sd, app = ab["estimate_mps2"], ab["sigma_mps2"], ab["applied_mps2"]
    parts = ", ".join(f"{n} {e:+.3f} +-{s:.3f}" for n, e, s in zip("xyz", est, sd, strict=True))
    blind = [n for n, s in zip("xyz", sd, strict=True) if s > UNOBSERVED_SIGMA]
    signed = [f"{b:+.3f}".replace("-0.000", "0.000") for b in app]
    used = (
        "subtracted " + " ".join(signed)
        if any(v != "0.000" for v in signed)
        else "none subtracted (within its uncertainty)"
    )
    return f"  accelerometer bias (body, m/s^2): {parts}; {used}" + (
        f"; {', '.join(blind)} not observed (no turns)" if blind else ""
    )


LISTED = 10  # alerts and warnings the table lists; it says how many more there are


def format_table(report: dict) -> str:
    """A readable summary of :func:`analyze`'s result."""
    fr = report["framing"]
    mavlink = fr["bytes_in"] > 0  # else DataFlash or ULog: records, not frames
    n = sum(report["messages"].values())
    lines = [
        f"{report['source']}: {report['duration_s']:.1f} s, {n} {'messages' if mavlink else 'records'}"
    ]
    if mavlink:
        lines.append(
            f"  framing: {fr['frames']} frames (MAVLink1 {fr['mavlink1_frames']}, MAVLink2 {fr['mavlink2_frames']}), "
            f"bad CRC {fr['bad_crc']}, unknown id {fr['unknown_msgid']}, junk {fr['junk_bytes']} B, truncated {fr['truncated_bytes']} B"
        )
    crc = bad_crc_line(fr) if mavlink else None
    if crc:
        lines.append(f"  {crc}")
    dmg = report.get("damage")
    if dmg:
        lines.append(f"  damaged log: {describe_damage(dmg)}")
    for v in report["vehicles"]:
        a = v["attitude"]
        lines.append(
            f"vehicle {v['sysid']} (autopilot compid {v['autopilot_compid']}, type {v['vehicle_type']}): "
            f"{len(v['segments'])} segment(s), {v['reboots']} reboot(s)"
        )
        lines.extend(f"  {line}" for line in flight_lines(v["summary"]))
        lines.extend(f"  {line}" for line in health_lines(v["autopilot_health"]))
        lag, low, trim = a.get("mag_delay_s"), a.get("imu_lag"), a.get("trim")
        lines.append(
            f"  IMU: {a['imu_source']} at {a['imu_rate_hz']:.1f} Hz; heading reference {a['declination_source']}"
            + (f"; compass {1000 * lag:.0f} ms behind the gyro" if lag else "")
            + (f"; ours led {low['ms']:.1f} ms (the {low['lowpass_hz']:g} Hz IMU low-pass, "
               f"{'INS_GYRO_FILTER' if low['from'] != 'default' else 'its default'})" if low else "")
            + (f"; ours turned by the board's trim (AHRS_TRIM, roll {trim['roll_deg']:.2f}, "
               f"pitch {trim['pitch_deg']:.2f} deg)" if trim else "")
        )  # fmt: skip
        bias_line = _accel_bias_line(a.get("accel_bias"))
        if bias_line:
            lines.append(bias_line)
        for c in a.get("accel_spare", ()):
            lines.append(
                f"  tilt reference from {c['t_s']:.1f} s: "
                + (f"{c['to']}'s accelerometer" if c["to"] else f"{a['imu_source']}'s own again")
                + f" ({a['imu_source']} reads {c['own_mean_g']:.3f} g on average)"
            )
        if a["reason"]:
            lines.append(f"  attitude: not scored: {a['reason']}")
        rows = []
        for label, key in COMPARISONS:
            s = a.get(key)
            if s:
                st = s.get("settled") or {}
                rows.append(
                    f"  {label:<24}{_deg(s['roll_rms_deg'])}{_deg(s['pitch_rms_deg'])}"
                    f"{_deg(s['yaw_rms_deg'])}{s['samples']:>8}  |"
                    f"{_deg(st.get('roll_rms_deg'))}{_deg(st.get('pitch_rms_deg'))}"
                    f"{_deg(st.get('yaw_rms_deg'))}{st.get('samples', 0):>8}"
                )
        odd = odd_one_out(a)
        if odd:
            rows.append(f"  {odd}")
        if rows:
            sw = a.get("settled") or {}
            start = sw.get("start_s")
            since = f"settled from {start:.1f} s" if start is not None else "never settled"
            lines.append(f"  {'attitude RMS (deg)':<24}{'whole log':^32}  |  {since}")
            lines.append(
                f"  {'':<24}{'roll':>8}{'pitch':>8}{'yaw':>8}{'samples':>8}  |"
                f"{'roll':>8}{'pitch':>8}{'yaw':>8}{'samples':>8}"
            )
            lines.extend(rows)
        dr = v["dead_reckoning"]
        if dr["vs_gps"]:
            d = dr["vs_gps"]
            lines.append(
                f"  dead reckoning vs GPS: RMS {d['rms_error_m']:.2f} m, max {d['max_error_m']:.2f} m over {d['distance_m']:.0f} m"
            )
        elif dr["reason"]:
            lines.append(f"  dead reckoning: {dr['reason']}")
        if dr["outage"]:
            o = dr["outage"]
            pct = (
                100 * o["error_m"] / o["distance_m"]
                if o["error_m"] is not None and o["distance_m"]
                else float("nan")
            )
            lines.append(
                f"  GPS outage {o['start_s']:g}+{o['seconds']:g} s: error {o['error_m']} m after {o['distance_m']} m ({pct:.1f} %)"
            )
        lines.append(f"  alerts: {len(v['alerts'])}")
        for al in v["alerts"][:LISTED]:
            end = f"{al['end_s']:.1f}" if al.get("end_s") is not None else "open"
            # a divergence has its peak; a silence (a stream stopped) its length
            size = ""
            if al.get("peak_deg") is not None:
                size = f"peak {al['peak_deg']:.2f} deg"
            elif al.get("silent_s") is not None:
                word = "silent" if al["axis"].endswith("_missing") else "for"
                n = al.get("count") or 1
                size = f"{word} {al['silent_s']:.1f} s" + (f" in {n} spells" if n > 1 else "")
            lines.append(f"    {al['axis']:<28} {al['start_s']:8.1f} .. {end}  {size}".rstrip())
            if al.get("cause"):
                lines.append(f"      cause: {al['cause']}")
        if len(v["alerts"]) > LISTED:
            lines.append(f"    and {len(v['alerts']) - LISTED} more (analyze --json has them all)")
        msgs = v.get("autopilot_messages") or []
        warn = [m for m in msgs if m["severity"] <= 4]
        if msgs:
            lines.append(
                f"  autopilot messages: {v.get('autopilot_messages_total', len(msgs))}"
                f" ({len(warn)} warnings or worse)"
            )
            for m in warn[:LISTED]:
                lines.append(f"    {m['t_s']:8.1f}  {m['text']}")
            if len(warn) > LISTED:
                lines.append(f"    and {len(warn) - LISTED} more warnings")
    t = report["timing"]
    lines.append(f"wall {t['wall_s']:.2f} s, {t['messages_per_s']} messages/s")
    return "\n".join(lines)
