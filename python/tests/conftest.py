"""Shared fixtures: the repository's scenarios, and a real two-node Ray cluster on 127.0.0.1."""

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# The test cluster runs without Ray's token authentication, whatever this machine holds: a local
# `ray.init()` leaves a token in ~/.ray/auth_token, after which a `ray start --head` turns token
# authentication on and the second node cannot join (ray 2.60). Set for this process (the driver
# of the in-process tests) and inherited by every `ray` and `python -m evlap.ray` it starts; the
# cluster listens on loopback addresses only.
os.environ["RAY_AUTH_MODE"] = "disabled"
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="session")
def lap_scenario_path() -> Path:
    """The one-lap validation case (a lap searches fast)."""
    return SCENARIOS / "ene1-suzuka.toml"


@pytest.fixture(scope="session")
def race_scenario_path() -> Path:
    return SCENARIOS / "kv40-race.toml"


@pytest.fixture(scope="session")
def evlap_bin() -> Path:
    """The `evlap` command of this checkout (``$EVLAP_BIN``, else the newer of
    target/release/evlap and target/debug/evlap: CI's `cargo test` builds the latter first), to
    check that the package gives the CLI's numbers."""
    if os.environ.get("EVLAP_BIN"):
        return Path(os.environ["EVLAP_BIN"])
    found = [p for p in (ROOT / "target/release/evlap", ROOT / "target/debug/evlap") if p.is_file()]
    if not found:
        pytest.fail("no evlap binary: build it with `cargo build` (or set EVLAP_BIN)")
    return max(found, key=lambda p: p.stat().st_mtime)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HEAD_IP, 0))
        return s.getsockname()[1]


def _ray_cli() -> str:
    exe = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    if exe is None:
        pytest.fail("the ray command is not installed (pip install ray)")
    return exe


#: The head's and the second node's addresses. Ray replaces 127.0.0.1 (and "localhost") by the
#: machine's routable address, so the nodes take two other addresses of the loopback network.
HEAD_IP, NODE_IP = "127.0.0.2", "127.0.0.3"


@pytest.fixture(scope="session")
def ray_cluster(tmp_path_factory):
    """A head node and a second node, each its own raylet with one logical CPU, on the loopback
    network only; stopped at the end of the session, also when a test fails. Yields the
    head's address (host:port)."""
    ray = _ray_cli()
    port = _free_port()
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    temp = tmp_path_factory.mktemp("ray")
    address = f"{HEAD_IP}:{port}"

    def stop():
        subprocess.run([ray, "stop", "--force"], env=env, capture_output=True, timeout=120)

    def run(args):
        r = subprocess.run([ray, *args], env=env, capture_output=True, text=True, timeout=180)
        if r.returncode != 0:
            stop()
            pytest.fail(f"ray {' '.join(args)} failed:\n{r.stdout}\n{r.stderr}")

    try:
        run(["start", "--head", "--node-ip-address", HEAD_IP, "--port", str(port),
             "--num-cpus", "1", "--include-dashboard=false", "--disable-usage-stats",
             "--temp-dir", str(temp)])
        run(["start", "--address", address, "--node-ip-address", NODE_IP,
             "--num-cpus", "1", "--disable-usage-stats"])
        yield address
    finally:
        stop()
