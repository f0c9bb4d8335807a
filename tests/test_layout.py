"""The package layout: one `mavkin` namespace, and the arrows between layers point one way."""

import ast
import os
import subprocess
import sys
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = {"service": "mavkin", "kinematics": "mavkin.kinematics", "web": "mavkin.web"}

# Who may import whom: a module of a layer imports only from layers of lower rank or
# its own folder. (commands -> outlets/sources -> hub -> pipeline -> kinematics;
# sources -> transport and wire format -> ingestion.)
RANK = {
    "": 0,  # mavkin/__init__.py: the version only
    "kinematics": 0,
    "counting": 0,
    "events": 1,
    "mavlink": 1,
    "transport": 1,
    "web": 1,
    "ingest": 2,
    "vehicle": 2,
    "sim": 2,
    "sources": 3,
    "hub": 3,
    "handoff": 3,
    "runner": 4,
    "view": 4,
    "session": 5,
    "split": 5,
    "outlets": 6,
    "commands": 7,
    "__main__": 8,
}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _modules():
    for folder, pkg in FOLDERS.items():
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(dirpath, f), os.path.join(ROOT, folder))
                    name = rel[:-3].replace(os.sep, ".")
                    name = pkg if name == "__init__" else f"{pkg}.{name.removesuffix('.__init__')}"
                    yield name, os.path.join(dirpath, f)


def test_import_service_fails_and_mavkin_imports_after_install(tmp_path):
    ok = subprocess.run(
        [sys.executable, "-c", "import mavkin, mavkin.kinematics, mavkin.web"], cwd=tmp_path
    )
    assert ok.returncode == 0
    for name in ("service", "kinematics", "web"):
        r = subprocess.run([sys.executable, "-c", f"import {name}"], cwd=tmp_path)
        assert r.returncode != 0, f"top-level {name!r} is importable"


def test_every_package_folder_is_listed_in_pyproject():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        listed = set(tomllib.load(f)["tool"]["setuptools"]["packages"])
    found = set()
    for folder, pkg in FOLDERS.items():
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            if "__init__.py" in files:
                rel = os.path.relpath(dirpath, os.path.join(ROOT, folder))
                found.add(pkg if rel == "." else f"{pkg}.{rel.replace(os.sep, '.')}")
    assert listed == found


def test_arrows_point_one_way():
    wrong = []
    for name, path in _modules():
        src = _layer(name)
        if src not in RANK:
            wrong.append(f"{name}: layer {src!r} has no rank in this test")
            continue
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + (
                    [f"{node.module}.{a.name}" for a in node.names]
                    if node.module == "mavkin"
                    else []
                )
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t.split(".")[0] in ("service", "kinematics", "web"):
                    wrong.append(f"{name} imports top-level {t}")
                if not t.startswith("mavkin.") or t.count(".") < 1:
                    continue
                dst = _layer(t)
                if dst in ("", "__version__") or dst == src:
                    continue
                if RANK.get(dst, 99) >= RANK[src]:
                    wrong.append(f"{name} ({src}) imports {t} ({dst})")
    assert wrong == []
