"""The documentation: it builds with every link good, the README stays short, the speed
page is `make bench`'s own output, the examples run, and no history is written where
the code and the docs say how things are now."""

from __future__ import annotations

import ast
import importlib.util
import io
import os
import re
import subprocess
import sys
import tokenize

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
PAGES = sorted(f for f in os.listdir(DOCS) if f.endswith(".md"))
CODE_DIRS = ("service", "kinematics", "web", "bench", "tests", "docker")

# a commit hash: 7-40 hex digits with a digit and a letter among them
HASH = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
# a date that is a constant of a spec, not of mavkin's history
SPEC_DATES = {"2015-01-01"}  # the MAVLink 2 signing timestamp's epoch


def _text(path: str) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


def test_the_docs_build_in_strict_mode(tmp_path):
    """mkdocs in strict mode: a missing page, a link to nowhere or to a missing anchor, a
    page left out of the navigation fails the build (mkdocs.yml's validation)."""
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    for page in PAGES:
        name = page.removesuffix(".md")
        built = tmp_path / ("index.html" if name == "index" else f"{name}/index.html")
        assert built.exists(), page


def test_a_broken_link_fails_the_build(tmp_path):
    """The check above can fail: a copy of docs/ with one bad anchor does not build."""
    import shutil

    shutil.copytree(DOCS, tmp_path / "docs")
    shutil.copy(os.path.join(ROOT, "mkdocs.yml"), tmp_path / "mkdocs.yml")
    guide = tmp_path / "docs" / "guide.md"
    guide.write_text(guide.read_text() + "\n[gone](api.md#no-such-section)\n")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict"], cwd=tmp_path,
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode != 0 and "no-such-section" in r.stderr


def test_the_readme_is_short_and_links_to_every_page():
    text = _text(os.path.join(ROOT, "README.md"))
    assert len(text.splitlines()) <= 300
    for page in PAGES:
        if page != "index.md":
            assert f"(docs/{page})" in text, page
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith("http"):
            assert os.path.exists(os.path.join(ROOT, target)), target


def test_the_speed_page_is_the_benchmark_suites_own_output():
    """docs/speed.md is written by `make bench` (bench/suite.py) and by nothing else: made
    again from its own figures, date and machine, it is the same text."""
    spec = importlib.util.spec_from_file_location("suite", os.path.join(ROOT, "bench", "suite.py"))
    suite = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(suite)
    text = _text(os.path.join(DOCS, "speed.md"))
    m = re.search(r"Written by `make bench` on (\S+) \((\d+) min\): (.*)\.\n", text)
    assert m, "docs/speed.md is not bench/suite.py's page"
    rows = []
    for line in text.splitlines()[7:]:
        figure, value, unit, ratio, baseline, goal = (c.strip() for c in line.strip("|").split("|"))
        rows.append({
            "figure": figure, "value": None if value == "-" else float(value.replace(",", "")),
            "unit": unit, "ratio": None if ratio == "-" else float(ratio.removesuffix("x")),
            "baseline": None if baseline == "-" else baseline, "goal": None if goal == "-" else goal,
        })  # fmt: skip
    assert len(rows) >= 20, "the table has every benchmark's rows"
    suite.machine = lambda: m.group(3)
    assert text == suite.speed_page(rows, m.group(1), float(m.group(2)))


def _comments(path: str) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python file, every comment of C."""
    src = _text(path)
    if path.endswith((".c", ".h")):
        return [
            (src.count("\n", 0, m.start()) + 1, m.group(0))
            for m in re.finditer(r"/\*.*?\*/|//[^\n]*", src, re.S)
        ]
    out = [
        (tok.start[0], tok.string)
        for tok in tokenize.generate_tokens(io.StringIO(src).readline)
        if tok.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                out.append((node.body[0].lineno, doc))
    return out


def _code_files():
    for top in CODE_DIRS:
        for dirpath, dirs, files in os.walk(os.path.join(ROOT, top)):
            dirs[:] = [d for d in dirs if d not in ("__pycache__", "vendor")]
            for f in files:
                if f.endswith((".py", ".c", ".h")):
                    yield os.path.join(dirpath, f)


def _history(text: str) -> list[str]:
    found = HASH.findall(text)
    found += [d for d in DATE.findall(text) if d not in SPEC_DATES]
    return found


def test_no_commit_hash_or_date_in_the_docs_or_the_code_comments():
    """History lives in git and CHANGELOG.md; the speed page carries only its own date."""
    bad = []
    for page in ["README.md", "CHANGELOG.md", *(os.path.join("docs", p) for p in PAGES)]:
        text = _text(os.path.join(ROOT, page))
        if page == os.path.join("docs", "speed.md"):
            text = text.replace(re.search(r"on (\S+) \(", text).group(1), "", 1)
        bad += [f"{page}: {h}" for h in _history(text)]
    for path in _code_files():
        for line, text in _comments(path):
            bad += [f"{os.path.relpath(path, ROOT)}:{line}: {h}" for h in _history(text)]
    assert not bad, bad


@pytest.mark.parametrize("text, found", [
    ("at commit 48f0c47 (2 cores)", ["48f0c47"]), ("the run of 2026-12-24", ["2026-12-24"]),
    ("since 2015-01-01", []), ("6378137 m, 1e-9, deadbeef", []),
])  # fmt: skip
def test_the_history_check_finds_hashes_and_dates(text, found):
    assert _history(text) == found


def test_the_kinematics_example_of_the_api_reference_runs():
    text = _text(os.path.join(DOCS, "api.md"))
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "kinematics" in b]
    namespace: dict = {}
    exec(compile(block, "docs/api.md", "exec"), namespace)
    k, C = namespace["k"], namespace["C"]
    assert abs(k.euler_to_dcm(k.dcm_to_euler(C, "123"), "123") - C).max() < 1e-14
    assert namespace["qs"].shape == (100_000, 4)
