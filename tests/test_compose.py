"""docker-compose.yml: valid for docker-compose, every mavkin command a valid invocation of
our CLI, the ports and endpoints of the services agree; and the stack built and brought up
on a real Docker engine with docker/compose.ci.yml (host networking, a Debian base image
made by docker/ci-base.sh, a zenoh-python router, SITL from ../shared/sitl), then down."""

import json
import os
import re
import shutil
import subprocess
import time

import pytest
from mavkin.commands.cli import build_parser

from .conftest import IN_CI, require
from .live import ROOT, free_port, try_json, wait_for
from .sitl import SITL_DIR, free_instance, sitl_binary


@pytest.fixture(scope="module")
def compose():
    yaml = require("yaml")
    exe = shutil.which("docker-compose")
    if exe is None:
        if IN_CI:
            pytest.fail("docker-compose is not installed (.ci/run installs Debian's package)")
        pytest.skip("docker-compose not installed")
    res = subprocess.run(
        [exe, "-f", "docker-compose.yml", "config"], cwd=ROOT, capture_output=True, text=True,
        env={**os.environ, "MAVKIN_TOKEN": ""}, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return yaml.safe_load(res.stdout)["services"]


def _entrypoint(dockerfile: str) -> list[str]:
    text = open(os.path.join(ROOT, dockerfile)).read()
    (ep,) = re.findall(r"^ENTRYPOINT\s+(\[.*?\])\s*$", text, re.M | re.S)
    return json.loads(ep.replace("\\\n", ""))


def _option(cmd: list[str], name: str) -> list[str]:
    return [cmd[i + 1] for i, a in enumerate(cmd) if a == name]


def test_services_and_images(compose):
    assert set(compose) == {"zenoh", "sitl", "ingest", "dashboard"}
    assert compose["zenoh"]["image"].startswith("eclipse/zenoh:")  # the official image, pinned
    assert not compose["zenoh"]["image"].endswith(":latest")
    sitl = compose["sitl"]["build"]
    assert sitl["dockerfile"] == "docker/sitl.Dockerfile" and sitl["args"]["ARDUPILOT_TAG"]
    text = open(os.path.join(ROOT, "docker/sitl.Dockerfile")).read()
    assert "--branch ${ARDUPILOT_TAG}" in text and "./waf copter" in text


def test_every_mavkin_command_is_a_valid_invocation(compose):
    parser = build_parser()
    mavkin = [
        n
        for n, s in compose.items()
        if s.get("build", {}).get("dockerfile") == "docker/mavkin.Dockerfile"
    ]
    assert sorted(mavkin) == ["dashboard", "ingest"]
    assert _entrypoint("docker/mavkin.Dockerfile") == ["mavkin"]
    docker = open(os.path.join(ROOT, "docker/mavkin.Dockerfile")).read()
    assert "pip install --no-cache-dir ." in docker
    # what pip builds from reaches the image: the C extension's setup.py and its source
    assert "COPY pyproject.toml setup.py README.md ./" in docker and "COPY kinematics " in docker
    assert "gcc" in docker
    for module in ("kinematics.propagators", "kinematics.eskf",
                   "kinematics.navigation", "kinematics.scalar", "kinematics.accelbias_kf",
                   "mavlink.framing", "vehicle.rows"):  # fmt: skip
        assert f"from mavkin.{module} import COMPILED; assert COMPILED" in docker  # all built
    for name in mavkin:
        args = parser.parse_args(compose[name]["command"])  # SystemExit on a bad one
        assert args.command == "run"
    assert parser.parse_args(compose["dashboard"]["command"]).source == "zenoh"


def test_ports_and_endpoints_agree(compose):
    zenoh_listen = _option(compose["zenoh"]["command"], "--listen")
    assert zenoh_listen == ["tcp/0.0.0.0:7447"]
    for name in ("ingest", "dashboard"):
        cmd = compose[name]["command"]
        (connect,) = _option(cmd, "--zenoh-connect")
        host, port = re.fullmatch(r"tcp/([\w-]+):(\d+)", connect).groups()
        assert host == "zenoh" and zenoh_listen[0].endswith(f":{port}")
        assert "zenoh" in compose[name]["depends_on"]
        assert _option(cmd, "--zenoh-mode") == ["client"]
    source = compose["ingest"]["command"][1]
    host, port = re.fullmatch(r"tcp:([\w-]+):(\d+)", source).groups()
    assert host == "sitl" and port in [str(p) for p in compose["sitl"]["expose"]]
    assert f"EXPOSE {port}" in open(os.path.join(ROOT, "docker/sitl.Dockerfile")).read()
    (http,) = _option(compose["dashboard"]["command"], "--http")
    published = compose["dashboard"]["ports"]
    (mapping,) = published
    host_ip, host_port, container = (
        (mapping["host_ip"], str(mapping["published"]), str(mapping["target"]))
        if isinstance(mapping, dict)
        else re.fullmatch(r"([\d.]+):(\d+):(\d+)(?:/tcp)?", mapping).groups()
    )
    assert http.endswith(f":{container}") and host_ip == "127.0.0.1"


BASE_IMAGE = "mavkin-base:bookworm"


def _docker_ready() -> None:
    """A Docker engine that answers and the base image: fail in CI (.ci/run starts dockerd
    and runs docker/ci-base.sh), skip elsewhere."""

    def missing(why):
        if IN_CI:
            pytest.fail(why)
        pytest.skip(why)

    if shutil.which("docker") is None or shutil.which("docker-compose") is None:
        missing("docker or docker-compose not installed (.ci/run installs Debian's)")
    if subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode != 0:
        missing("no Docker engine answers (.ci/run starts dockerd)")
    probe = subprocess.run(["docker", "image", "inspect", BASE_IMAGE], capture_output=True)
    if probe.returncode != 0:
        missing(f"no {BASE_IMAGE} image: make it with docker/ci-base.sh")


def _project_containers(project: str) -> list[str]:
    out = subprocess.run(
        ["docker", "ps", "-aq", "--filter", f"label=com.docker.compose.project={project}"],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    return out.stdout.split()


@pytest.mark.compose
def test_the_stack_comes_up_serves_and_goes_down(tmp_path):
    """docker-compose.yml with docker/compose.ci.yml: mavkin's image built, the four
    services up, the dashboard's health, SITL's vehicle online at its IMU rate, estimates
    on zenoh at the host; then down, and nothing of the project left."""
    yaml = require("yaml")
    zenoh = require("zenoh")
    _docker_ready()
    sitl_binary("arducopter")
    t0 = time.monotonic()
    instance = free_instance()
    zport, http, ingest_http = free_port(), free_port(), free_port()
    env = {
        **os.environ, "MAVKIN_TOKEN": "", "MAVKIN_CI_BASE": BASE_IMAGE,
        "MAVKIN_CI_SITL_DIR": SITL_DIR, "MAVKIN_CI_SITL_INSTANCE": str(instance),
        "MAVKIN_CI_SITL_PORT": str(5760 + 10 * instance), "MAVKIN_CI_ZENOH_PORT": str(zport),
        "MAVKIN_CI_HTTP_PORT": str(http), "MAVKIN_CI_INGEST_HTTP_PORT": str(ingest_http),
    }  # fmt: skip
    files = ["-f", "docker-compose.yml", "-f", "docker/compose.ci.yml"]
    merged = subprocess.run(
        ["docker-compose", *files, "config"], cwd=ROOT, env=env, capture_output=True,
        text=True, timeout=60,
    )  # fmt: skip
    assert merged.returncode == 0, merged.stderr
    config = yaml.safe_load(merged.stdout)
    for service in config["services"].values():
        # host networking publishes nothing, and the engine refuses a port mapping with it
        assert service["network_mode"] == "host"
        service.pop("ports", None)
    path = tmp_path / "compose.yml"
    path.write_text(yaml.safe_dump(config))
    project = f"mavkinci{os.getpid()}"
    compose = ["docker-compose", "-p", project, "-f", str(path)]

    def run(*args, timeout=300):
        res = subprocess.run(
            [*compose, *args], cwd=ROOT, env=env, capture_output=True, text=True,
            timeout=timeout,
        )  # fmt: skip
        assert res.returncode == 0, f"{' '.join(args)}: {res.stderr[-3000:]}"
        return res

    run("build", "zenoh")  # the image of zenoh, ingest and dashboard alike
    try:
        run("up", "-d", "--no-build")
        url = f"http://127.0.0.1:{http}"
        wait_for(lambda: try_json(url + "/api/health"), 60, what="the dashboard's health")

        def vehicle():
            for v in try_json(url + "/api/vehicles") or []:
                if v["online"] and (v.get("imu_rate_hz") or 0) > 40:
                    return v
            return None

        v = wait_for(vehicle, 120, what="SITL's vehicle online at its IMU rate")
        assert v["imu_source"] == "RAW_IMU"
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("client"))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{zport}"]))
        session = zenoh.open(conf)
        try:
            seen = []
            sub = session.declare_subscriber(
                "mavkin/**", lambda s: seen.append((str(s.key_expr), s.payload.to_string()))
            )
            estimate = wait_for(
                lambda: [x for x in seen if x[0].endswith("estimate/attitude")],
                30,
                what="an estimate on zenoh at the host",
            )
            assert "roll" in json.loads(estimate[-1][1])
            sub.undeclare()
        finally:
            session.close()
    finally:
        logs = subprocess.run(
            [*compose, "logs", "--tail", "20"], cwd=ROOT, env=env, capture_output=True,
            text=True, timeout=60,
        ).stdout  # fmt: skip
        run("down", "--remove-orphans", "--timeout", "10", timeout=180)
        # the images a rebuild replaced, so that runs on one machine do not fill its disk
        subprocess.run(
            ["docker", "image", "prune", "-f", "--filter", "label=org.mavkin.image=ci"],
            capture_output=True, timeout=120,
        )  # fmt: skip
    assert _project_containers(project) == [], logs
    elapsed = time.monotonic() - t0
    print(f"compose: built, up, checked and down in {elapsed:.0f} s")
    assert elapsed < 300, f"the compose test took {elapsed:.0f} s"
