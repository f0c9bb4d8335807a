"""``mavkin analyze`` of many logs: local worker processes, one row per log.

Every log goes through the same :func:`~mavkin.commands.analyze.analyze` as a single
one; a log that fails is reported with its reason and never stops the others.
"""

from __future__ import annotations

import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed

from mavkin.commands.analyze import analyze, describe_damage
from mavkin.commands.progress import ProgressBar
from mavkin.sources import LOG_SUFFIXES, SourceError
from mavkin.vehicle.pipeline import PipelineSettings


def expand(paths: list[str]) -> list[str]:
    """Files as given, and the logs (.tlog, .bin, .ulg) in any folder given, sorted."""
    out: list[str] = []
    for p in paths:
        if os.path.isdir(p):
            found = sorted(
                os.path.join(root, f)
                for root, _, files in os.walk(p)
                for f in files
                if f.lower().endswith(LOG_SUFFIXES)
            )
            if not found:
                raise SourceError(f"no logs (.tlog, .bin, .ulg) in the folder {p!r}")
            out.extend(found)
        else:
            out.append(p)
    return out


def analyze_one(path: str, settings: PipelineSettings) -> dict:
    """One log's report, or ``{"source": ..., "error": why}``: never raises."""
    try:
        return analyze(path, settings=settings, progress=False)
    except SourceError as exc:
        return {"source": os.path.basename(path), "path": path, "error": str(exc)}
    except Exception as exc:  # a log that breaks the analysis is reported, not fatal
        return {
            "source": os.path.basename(path),
            "path": path,
            "error": f"{type(exc).__name__}: {exc}",
        }


def analyze_bytes(name: str, data: bytes, settings: PipelineSettings) -> dict:
    """On a Dask worker that cannot see the file: the log's bytes, analysed from a temporary
    file of the same suffix (the reader picks the format from it)."""
    import tempfile

    suffix = os.path.splitext(name)[1]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, os.path.basename(name) or f"log{suffix}")
        with open(path, "wb") as f:
            f.write(data)
        out = analyze_one(path, settings)
    if "path" in out:
        out["path"] = name
    return out


def _on_dask(paths, settings, scheduler: str, send: bool, bar) -> list[dict]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise SourceError("--dask needs dask.distributed: pip install 'mavkin[fleet]'") from None
    try:
        client = Client(scheduler, timeout=5)
    except (OSError, TimeoutError) as exc:
        raise SourceError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
    results: list[dict | None] = [None] * len(paths)
    try:
        futures = {}
        for i, p in enumerate(paths):
            if send:
                try:
                    with open(p, "rb") as f:
                        data = f.read()
                except OSError as exc:
                    results[i] = {"source": os.path.basename(p), "path": p, "error": str(exc)}
                    continue
                fut = client.submit(analyze_bytes, p, data, settings, pure=False)
            else:
                fut = client.submit(analyze_one, p, settings, pure=False)
            futures[fut] = i
        for n, fut in enumerate(dask_completed(list(futures)), 1):
            i = futures[fut]
            try:
                results[i] = fut.result()
            except Exception as exc:  # a worker lost, or the task failed there
                results[i] = {"source": os.path.basename(paths[i]), "path": paths[i],
                              "error": f"on the cluster: {type(exc).__name__}: {exc}"}  # fmt: skip
            if bar is not None:
                bar.update(n)
    finally:
        client.close()
    return results


def analyze_many(
    paths: list[str],
    settings: PipelineSettings,
    jobs: int | None = None,
    progress: bool = True,
    dask: str | None = None,
    dask_send: bool = False,
) -> dict:
    """``{"logs": [...in the order given...], "summary": {...}}``: on ``jobs`` local
    processes, or on the Dask cluster at ``dask`` (workers read the paths, or get the
    bytes with ``dask_send``)."""
    jobs = max(1, jobs or os.cpu_count() or 1)
    results: list[dict | None] = [None] * len(paths)
    bar = ProgressBar(len(paths), f"analyze {len(paths)} logs") if progress else None
    if dask:
        results = _on_dask(paths, settings, dask, dask_send, bar)
    elif jobs == 1:
        for i, p in enumerate(paths):
            results[i] = analyze_one(p, settings)
            if bar is not None:
                bar.update(i + 1)
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(paths))) as pool:
            futures = {pool.submit(analyze_one, p, settings): i for i, p in enumerate(paths)}
            for n, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                if bar is not None:
                    bar.update(n)
    if bar is not None:
        bar.close()
    return {"logs": results, "summary": summarize(results)}


def summarize(logs: list[dict]) -> dict:
    ok = [r for r in logs if "error" not in r]
    vehicles = [v for r in ok for v in r["vehicles"]]

    def worst(key: str, axis: str) -> float | None:
        vals = [v["attitude"][key][f"{axis}_rms_deg"] for v in vehicles if v["attitude"].get(key)]
        return max(vals) if vals else None

    return {
        "logs": len(logs),
        "failed": len(logs) - len(ok),
        "vehicles": len(vehicles),
        "duration_s": round(sum(r["duration_s"] for r in ok), 3),
        "messages": sum(sum(r["messages"].values()) for r in ok),
        "alerts": sum(len(v["alerts"]) for v in vehicles),
        "worst_vs_autopilot_rms_deg": {
            a: worst("vs_autopilot", a) for a in ("roll", "pitch", "yaw")
        },
        "worst_vs_truth_rms_deg": {a: worst("vs_truth", a) for a in ("roll", "pitch", "yaw")},
        "wall_s": round(sum(r["timing"]["wall_s"] for r in ok), 3),
    }


def _rms(s: dict | None) -> str:
    if not s:
        return f"{'-':>17}"
    return f"{s['roll_rms_deg']:5.2f} {s['pitch_rms_deg']:5.2f} {s['yaw_rms_deg']:5.2f}"


def format_fleet_table(result: dict) -> str:
    """One row per vehicle of each log (a failed log: one row with its reason)."""
    rows = [
        f"{'log':<34} {'veh':>4} {'dur s':>7} {'ours-autopilot deg':>17} {'ours-truth deg':>17} "
        f"{'DR m':>6} {'alerts':>6}  problems",
    ]
    for r in result["logs"]:
        name = r["source"][:34]
        if "error" in r:
            rows.append(
                f"{name:<34} {'':>4} {'':>7} {'':>17} {'':>17} {'':>6} {'':>6}  {r['error']}"
            )
            continue
        if not r["vehicles"]:
            rows.append(
                f"{name:<34} {'':>4} {r['duration_s']:7.1f} {'':>17} {'':>17} {'':>6} {'':>6}  no vehicle"
            )
        for v in r["vehicles"]:
            a, d = v["attitude"], v["dead_reckoning"]
            dr = d["vs_gps"]["rms_error_m"] if d.get("vs_gps") else math.nan
            damage = describe_damage(r["damage"]) if r.get("damage") else None
            problems = "; ".join(x for x in (damage, a.get("reason"), d.get("reason")) if x)
            rows.append(
                f"{name:<34} {v['sysid']:>4} {r['duration_s']:7.1f} {_rms(a.get('vs_autopilot'))} "
                f"{_rms(a.get('vs_truth'))} {dr:6.2f} {len(v['alerts']):>6}  {problems}"
            )
    s = result["summary"]
    rows.append(
        f"{s['logs']} logs ({s['failed']} failed), {s['vehicles']} vehicles, "
        f"{s['duration_s']:.0f} s of flight, {s['alerts']} alerts"
    )
    return "\n".join(rows)


def main_many(args, settings: PipelineSettings, paths: list[str], dump) -> int:
    if args.report or args.series:
        raise SourceError("--report and --series take one log: give a single FILE")
    result = analyze_many(
        paths, settings, jobs=args.jobs, progress=not args.no_progress, dask=args.dask,
        dask_send=args.dask_send,
    )  # fmt: skip
    if args.json:
        dump(result)
    else:
        print(format_fleet_table(result))
    failed = result["summary"]["failed"]
    if failed:
        print(f"mavkin: {failed} of {len(paths)} logs failed (see the table)", file=sys.stderr)
    return 0
