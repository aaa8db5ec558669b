"""Searches on a real two-node Ray cluster on 127.0.0.1 (the `ray_cluster` fixture): the same
result as in one process, bit for bit; the same result when a worker is killed mid-generation
or the driver is killed and resumed; clear exits for bad input."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import evlap

ray = pytest.importorskip("ray")
from evlap.ray import RayEvaluator, _split  # noqa: E402

from conftest import HEAD_IP  # noqa: E402

BUDGET = dict(evals=300, population=16, objective="lap", seed=5, bound=False)


@pytest.fixture(scope="module")
def single(lap_scenario_path):
    """The reference: the same search in this process."""
    return evlap.optimise(evlap.Scenario.load(lap_scenario_path), **BUDGET)


@pytest.fixture
def connected(ray_cluster):
    ray.init(address=ray_cluster, _node_ip_address=HEAD_IP, include_dashboard=False,
             log_to_driver=False, logging_level="ERROR")
    try:
        yield ray_cluster
    finally:
        ray.shutdown()


def test_split_covers_every_index_once():
    for n, k in [(10, 3), (3, 5), (4096, 2), (1, 1)]:
        parts = _split(n, k)
        assert [i for s in parts for i in range(n)[s]] == list(range(n))
        sizes = [s.stop - s.start for s in parts]
        assert max(sizes) - min(sizes) <= 1


def test_one_actor_per_node(connected, lap_scenario_path):
    ev = RayEvaluator(lap_scenario_path, {"objective": "lap"})
    try:
        nodes = {ray.get(w.info.remote())["node_id"] for w in ev.workers}
        assert len(ev.workers) == 2 and len(nodes) == 2
    finally:
        ev.shutdown()


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_a_distributed_run_equals_the_single_process_one(connected, lap_scenario_path, single,
                                                         workers):
    sc = evlap.Scenario.load(lap_scenario_path)
    ev = RayEvaluator(lap_scenario_path, {"objective": "lap"}, workers=workers)
    try:
        r = evlap.optimise(sc, evaluator=ev, **BUDGET)
    finally:
        ev.shutdown()
    assert ev.generations > 5 and ev.candidates > 100
    assert r.cost_s == single.cost_s
    assert np.array_equal(r.x, single.x)
    assert r.evaluations == single.evaluations and r.steps == single.steps


def test_a_killed_worker_changes_nothing(connected, lap_scenario_path, single):
    sc = evlap.Scenario.load(lap_scenario_path)
    ev = RayEvaluator(lap_scenario_path, {"objective": "lap"})
    head = ray.get_runtime_context().get_node_id()
    infos = [ray.get(w.info.remote()) for w in ev.workers]
    victim = next(i for i in infos if i["node_id"] != head)
    killed = []

    def kill(generation):
        if generation == 3 and not killed:
            os.kill(victim["pid"], signal.SIGKILL)
            killed.append(generation)

    ev.on_sent = kill
    try:
        r = evlap.optimise(sc, evaluator=ev, **BUDGET)
        after = [ray.get(w.info.remote()) for w in ev.workers]
    finally:
        ev.shutdown()
    assert killed == [3]
    # The victim's actor was restarted (a new process) and the run ended as the reference.
    assert victim["pid"] not in {i["pid"] for i in after}
    assert r.cost_s == single.cost_s
    assert np.array_equal(r.x, single.x)
    assert r.evaluations == single.evaluations


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "evlap.ray", *args], capture_output=True,
                          text=True, timeout=600, **kw)


def _summary(d):
    return json.loads((d / "summary.json").read_text())


def test_a_killed_driver_resumes_to_the_same_result(ray_cluster, lap_scenario_path, tmp_path):
    args = ["optimise", str(lap_scenario_path), "--address", ray_cluster,
            "--node-ip-address", HEAD_IP, "--evals", "600",
            "--population", "16", "--objective", "lap", "--seed", "7", "--no-bound"]
    whole = tmp_path / "whole"
    r = _cli(*args, "--out", str(whole))
    assert r.returncode == 0, r.stderr
    assert "workers 2" in r.stderr

    cut = tmp_path / "cut"
    p = subprocess.Popen([sys.executable, "-m", "evlap.ray", *args, "--out", str(cut)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    swarm = cut / "checkpoint" / "swarm.checkpoint"
    t0 = time.monotonic()
    while not swarm.exists() and p.poll() is None and time.monotonic() - t0 < 300:
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    assert p.wait() == -signal.SIGKILL, "the driver ended before it could be killed"
    assert not (cut / "summary.json").exists()
    r = _cli("optimise", "--address", ray_cluster, "--node-ip-address", HEAD_IP,
             "--resume", str(cut))
    assert r.returncode == 0, r.stderr
    a, b = _summary(whole), _summary(cut)
    assert a["cost_s"] == b["cost_s"] and a["x"] == b["x"]
    assert a["evaluations"] == b["evaluations"]
    assert b["generations_on_ray"] < a["generations_on_ray"]


def test_an_unreachable_cluster_is_exit_2(lap_scenario_path, tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = _cli("optimise", str(lap_scenario_path), "--address", f"127.0.0.1:{port}",
             "--evals", "50", "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "cannot be reached" in r.stderr


def test_a_missing_scenario_is_exit_2(tmp_path):
    r = _cli("optimise", str(tmp_path / "nope.toml"), "--evals", "50")
    assert r.returncode == 2
    assert "no such scenario file" in r.stderr


def test_a_bad_duration_is_a_usage_error(lap_scenario_path):
    r = _cli("optimise", str(lap_scenario_path), "--time", "5x")
    assert r.returncode == 2 and "duration" in r.stderr
