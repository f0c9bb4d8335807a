"""docker-compose.yml: valid for docker-compose, every mavkin command a valid invocation of
our CLI, and the ports and endpoints of the services agree. (No Docker engine runs here:
what needs one, building and running the images, is not tested.)"""

import json
import os
import re
import shutil
import subprocess

import pytest
from mavkin.commands.cli import build_parser

from .conftest import IN_CI, require
from .live import ROOT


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
    for module in ("kinematics.propagators", "kinematics.complementary_compiled",
                   "kinematics.navigation", "kinematics.scalar", "mavlink.framing",
                   "transport.udp", "vehicle.rows"):  # fmt: skip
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
