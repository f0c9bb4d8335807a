"""Shared test helpers: hypothesis strategies for rotations, scipy adapters."""

from __future__ import annotations

import importlib
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

settings.register_profile(
    "mavkin", deadline=None, max_examples=200, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("mavkin")

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

# Files whose tests run live services, links or browsers against real time (staleness,
# rates, answer times): `make test` runs them one at a time, after the rest, which run
# two at a time (pytest -n 2; the rest are numbers and files, with no clock in them). A
# test marked ``serial`` in another file is one of them too.
SERIAL = frozenset({
    "test_api.py", "test_api_options.py", "test_api_schema.py",
    "test_compose.py", "test_dashboard.py", "test_dashboard_pages.py", "test_forward.py",
    "test_hostile.py", "test_hostile_load.py", "test_link.py", "test_link_udp.py",
    "test_record.py", "test_signing.py", "test_sitl_copter.py", "test_sitl_plane.py",
    "test_web_process.py", "test_zenoh.py", "test_zenoh_network.py",
})  # fmt: skip


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SERIAL:
            item.add_marker(pytest.mark.serial)


finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quaternions(draw):
    """Unit quaternions, scalar first, uniformly-ish over SO(3) (normalised 4-vectors)."""
    v = np.array([draw(finite) for _ in range(4)])
    n = np.linalg.norm(v)
    if n < 1e-3:
        v, n = np.array([1.0, 0.0, 0.0, 0.0]), 1.0
    return v / n


@st.composite
def rotation_vectors(draw, max_angle: float = np.pi):
    axis = np.array([draw(finite) for _ in range(3)])
    n = np.linalg.norm(axis)
    if n < 1e-3:
        axis, n = np.array([0.0, 0.0, 1.0]), 1.0
    angle = draw(st.floats(0.0, max_angle))
    return axis / n * angle


def scipy_to_quat(r) -> np.ndarray:
    """scipy Rotation (active, scalar last) -> our quaternion (scalar first, [NB] = R(q))."""
    x = r.as_quat()
    return np.concatenate([x[..., 3:], x[..., :3]], axis=-1)


def scipy_dcm(r) -> np.ndarray:
    """Our [BN] of a scipy Rotation: scipy's active matrix is [NB]."""
    return np.swapaxes(r.as_matrix(), -1, -2)


def same_rotation_quat(a, b, atol=1e-12) -> bool:
    """Quaternions equal up to sign."""
    a, b = np.asarray(a), np.asarray(b)
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    return bool(np.all(d <= atol))


def require(module: str):
    """Import a module; skip locally when missing, fail in CI (where everything must exist)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        if IN_CI:
            raise
        pytest.skip(f"{module} not installed")


# ---------------------------------------------------------------- service helpers

DATA = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "..", "shared", "data"
)
DATA = os.path.normpath(DATA)


def shared_log(name: str) -> str:
    """Path of a log in ../shared/data; fails in CI, skips locally when absent."""
    path = os.path.join(DATA, name)
    if not os.path.exists(path):
        if IN_CI:
            pytest.fail(f"missing shared data file {path}")
        pytest.skip(f"{path} not present")
    return path


def write_sim_tlog(path, duration: float, **options) -> str:
    """Write a simulator tlog (deterministic) and return its path."""
    from mavkin.sim import Simulator
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    sim = Simulator(**options)
    w = TlogWriter(str(path))
    for t, raw in sim.frames(duration):
        w.write(EPOCH0 + t, raw)
    w.close()
    return str(path)


def ingest_all(chunks):
    """Run ``(t_host, bytes)`` chunks through a fresh Ingestor; return (ingestor, events)."""
    from mavkin.ingest import Ingestor

    ing = Ingestor()
    events = []
    for t, b in chunks:
        events.extend(ing.feed(b, t))
    events.extend(ing.flush(0.0))
    return ing, events


def run_pipeline(chunks, settings=None):
    """Chunks through ingestion and a hub of VehiclePipelines; returns the hub."""
    from mavkin.session import Session
    from mavkin.vehicle.pipeline import PipelineSettings

    session = Session(settings or PipelineSettings(record=True))
    session.feed(chunks)
    return session.hub


@pytest.fixture(scope="session")
def vibe_report():
    """``analyze`` of the shared vibration SITL log, once for every test that reads it
    (read only: a test must not change it)."""
    from mavkin.commands.analyze import analyze

    return analyze(shared_log("copter_vibe_motor_guided_loops.tlog"), progress=False)


@pytest.fixture(scope="session")
def square_log(tmp_path_factory):
    return write_sim_tlog(
        tmp_path_factory.mktemp("sim") / "square.tlog", 120.0, scenario="square", seed=3
    )


@pytest.fixture(scope="module")
def browser():
    from .browser import ARTIFACTS, CHROMIUM, FLAGS

    sync_api = require("playwright.sync_api")
    if not os.path.exists(CHROMIUM):
        if IN_CI:
            pytest.fail("chromium is not installed (.ci/run installs Debian's package)")
        pytest.skip("chromium not installed")
    os.makedirs(ARTIFACTS, exist_ok=True)
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def skip_without_kernel(compiled: bool):
    """Skip a test of a C kernel where mavkin was installed without a C compiler (its
    Python reference runs instead), except on CI, where a missing build must fail."""
    return pytest.mark.skipif(
        not compiled and os.environ.get("CI") != "true",
        reason="mavkin was installed without a C compiler (the reference runs)",
    )


def assert_built_on_ci(compiled: bool, source: str) -> None:
    """On CI a failed build (the extensions are optional for pip) must not pass unseen."""
    if os.environ.get("CI") != "true":
        pytest.skip("CI only: a machine may lack gcc")
    assert compiled, f"{source} was not built: is gcc installed?"
