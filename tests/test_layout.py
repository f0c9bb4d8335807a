"""The package layout: one `mavkin` namespace, and the arrows between layers point one way."""

import ast
import os
import subprocess
import sys
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FOLDERS = {"service": "mavkin", "kinematics": "mavkin.kinematics", "web": "mavkin.dashboard"}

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
    "dashboard": 1,
    "ingest": 2,
    "vehicle": 2,
    "sim": 2,
    "sources": 3,
    "hub": 3,
    "handoff": 3,
    "replay": 3,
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
        [sys.executable, "-c", "import mavkin, mavkin.kinematics, mavkin.dashboard"], cwd=tmp_path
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


# the standard library's own private names that are its documented API
STDLIB_PRIVATE = {"os._exit"}


def private_reaches(tree: ast.AST) -> list[tuple[int, str]]:
    """``obj._name`` where ``obj`` is not ``self`` or ``cls``: one part reading or writing
    another's private attribute (or a class's private method called on it by name)."""
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        if not node.attr.startswith("_") or node.attr.startswith("__"):
            continue
        if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            continue
        text = ast.unparse(node)
        if text not in STDLIB_PRIVATE:
            found.append((node.lineno, text))
    return found


def private_imports(tree: ast.AST, folder: str) -> list[tuple[int, str]]:
    """``from M import _name`` of a private function, class or constant of another module
    (a private module, such as a compiled kernel, is fine: ``folder`` holds its file)."""
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        for alias in node.names:
            n = alias.name
            if not n.startswith("_") or n.startswith("__"):
                continue
            if any(f.split(".")[0] == n for f in os.listdir(folder)) or n in COMPILED_TWINS:
                continue  # a module of the package
            found.append((node.lineno, f"from {node.module} import {n}"))
    return found


def _compiled_twins() -> set[str]:
    """The modules that exist only as Cython's compiled copies of a .py: setup.py's CYTHON."""
    with open(os.path.join(ROOT, "setup.py"), encoding="utf-8") as f:
        tree = ast.parse(f.read())
    (table,) = [
        n.value for n in tree.body
        if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "CYTHON"
    ]  # fmt: skip
    return {ast.literal_eval(k).rsplit(".", 1)[1] for k in table.keys}


COMPILED_TWINS = _compiled_twins()


def test_parts_talk_through_public_names():
    """No module of the package touches another object's private attribute or imports
    another module's private names: each part gives what others need through public
    methods, properties and names."""
    wrong = []
    for name, path in _modules():
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read())
        wrong += [f"{name}:{line}: {text}" for line, text in private_reaches(tree)]
        folder = os.path.dirname(path)
        wrong += [f"{name}:{line}: {text}" for line, text in private_imports(tree, folder)]
    assert wrong == []


def test_the_private_reach_check_finds_one():
    tree = ast.parse("def f(p, rec):\n    p._sq += 1\n    self._ok = rec._data\n    os._exit(0)")
    assert private_reaches(tree) == [(2, "p._sq"), (3, "rec._data")]
    here = os.path.join(ROOT, "kinematics")
    tree = ast.parse("from mavkin.vehicle.deferred import _in_window\nfrom . import _cython")
    assert private_imports(tree, here) == [(1, "from mavkin.vehicle.deferred import _in_window")]


MAX_LINES = 400
SOURCE_ENDINGS = (".py", ".pyx", ".c", ".h", ".js", ".html", ".css")


def _tracked_sources() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [p for p in out if p.endswith(SOURCE_ENDINGS)]


def test_every_source_file_is_400_lines_or_fewer():
    """The package, its tests, benchmarks and the dashboard alike: a file longer than this
    is split by what its parts do (helpers of several test files live in tests/ as
    modules of their own)."""
    long = {}
    for path in _tracked_sources():
        with open(os.path.join(ROOT, path), encoding="utf-8") as f:
            n = sum(1 for _ in f)
        if n > MAX_LINES:
            long[path] = n
    assert long == {}


def test_the_serial_files_are_test_files_that_exist():
    """A name in conftest's SERIAL that matches no file would let its tests run two at a
    time, against the clocks they measure."""
    from .conftest import SERIAL

    here = set(os.listdir(os.path.join(ROOT, "tests")))
    assert SERIAL <= here, SERIAL - here
