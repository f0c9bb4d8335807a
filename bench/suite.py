"""``make bench``: every benchmark in bench/, then one table of their headline figures.

Each script runs as a child process (its own output goes to the terminal as it comes)
and records its figures through ``bench._timing.record`` in a file this run reads back.
The table gives each figure, its ratio to the baseline measured in the same run where
there is one (above 1: mavkin faster), and the goal; the header names the date, the
machine and the command. A whole run that succeeds also writes the table to
docs/speed.md, which is that page's only source.

    .venv/bin/python bench/suite.py                 # all of them (about 15 minutes)
    .venv/bin/python bench/suite.py ingest analyze  # some
    .venv/bin/python bench/suite.py --markdown      # the table as Markdown
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SPEED_PAGE = os.path.join(HERE, "..", "docs", "speed.md")
SCRIPTS = (
    "kinematics", "ingest", "estimator", "analyze", "fleet", "zenoh", "load", "fanout", "fuzz",
    "accuracy",
)  # fmt: skip


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.3g}" if abs(v) < 10 else f"{v:.1f}"


def table(rows: list[dict], markdown: bool) -> str:
    head = ("figure", "value", "unit", "ratio", "baseline (same run)", "goal")
    body = [
        (r["figure"], _fmt(r["value"]), r["unit"],
         "-" if r["ratio"] is None else f"{r['ratio']:.2f}x", r["baseline"] or "-", r["goal"] or "-")
        for r in rows
    ]  # fmt: skip
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(x[i]) for x in (head, *body)) for i in range(len(head))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(x, widths, strict=True)) for x in (head, *body)
    )


def machine() -> str:
    """The processor, its cores, the OS and Python, in one line."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def speed_page(rows: list[dict], when: str, minutes: float) -> str:
    """docs/speed.md: this run's table, its machine and its date."""
    return (
        "# Speed\n\n"
        f"Written by `make bench` on {when} ({minutes:.0f} min): {machine()}.\n"
        "What each row measures and against what: [benchmarks](benchmarks.md).\n\n"
        f"{table(rows, markdown=True)}\n"
    )


def main(argv: list[str]) -> int:
    markdown = "--markdown" in argv
    names = [a for a in argv if not a.startswith("--")] or list(SCRIPTS)
    unknown = [n for n in names if n not in SCRIPTS]
    if unknown:
        print(f"unknown benchmark(s) {unknown}: one of {', '.join(SCRIPTS)}", file=sys.stderr)
        return 2
    fd, record_path = tempfile.mkstemp(suffix=".jsonl")
    os.close(fd)
    env = {**os.environ, "MAVKIN_BENCH_RECORD": record_path}
    failed = []
    took = {}
    for name in names:
        print(f"== bench/{name}.py", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, os.path.join(HERE, f"{name}.py")], env=env)
        took[name] = time.perf_counter() - t0
        if rc != 0:
            failed.append(name)
    with open(record_path, encoding="utf-8") as f:
        rows = [json.loads(line) for line in f if line.strip()]
    os.unlink(record_path)
    when = datetime.date.today().isoformat()
    cmd = "make bench" if names == list(SCRIPTS) else "python bench/suite.py " + " ".join(names)
    print()
    minutes = sum(took.values()) / 60
    print(f"{when}, {machine()}, `{cmd}` ({minutes:.0f} min)")
    print(table(rows, markdown))
    if failed:
        print(f"failed: {', '.join(failed)}")
        return 1
    if names == list(SCRIPTS):
        with open(SPEED_PAGE, "w", encoding="utf-8") as f:
            f.write(speed_page(rows, when, minutes))
        print(f"wrote {os.path.relpath(SPEED_PAGE)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
