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


#: A robust run small enough for the test cluster: kv40's lap (its scenario has the
#: [uncertainty] the robust search samples), coarse profiles, the climbs' shift space.
ROBUST_ARGS = ["--evals", "120", "--population", "8", "--objective", "lap", "--seed", "2",
               "--no-bound", "--target-knots", "6", "--cap-knots", "3",
               "--shifts", "per-gear-climbs", "--robust", "--samples", "3",
               "--robust-evals", "40", "--out-of-sample", "12"]


def test_a_robust_run_on_the_cluster_equals_the_single_process_one(ray_cluster,
                                                                   race_scenario_path, tmp_path):
    out = tmp_path / "robust"
    r = _cli("optimise", str(race_scenario_path), "--address", ray_cluster,
             "--node-ip-address", HEAD_IP, *ROBUST_ARGS, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "robust" in r.stdout and (out / "robust_strategy.toml").exists()
    s = _summary(out)
    ref = evlap.optimise(evlap.Scenario.load(race_scenario_path), evals=120, population=8,
                         objective="lap", seed=2, bound=False, target_knots=6, cap_knots=3,
                         shifts="per-gear-climbs",
                         robust={"samples": 3, "evals": 40, "out_of_sample": 12})
    assert s["cost_s"] == ref.cost_s and s["x"] == ref.x.tolist()
    rob = s["robust"]
    # The robust search's generations went to the cluster, and came back as in one process.
    assert rob["candidates_on_ray"] > 0 and rob["samples"] == 3
    assert rob["cost_s"] == ref.robust.cost_s and rob["x"] == ref.robust.x.tolist()
    assert rob["robust"] == ref.robust.robust and rob["deterministic"] == ref.robust.deterministic
    assert json.loads((out / "run.json").read_text())["shifts"] == "per-gear-climbs"


def test_bad_populations_are_refused_and_no_worker_dies(connected, lap_scenario_path):
    ev = RayEvaluator(lap_scenario_path, {"objective": "lap"})
    try:
        sp = evlap.space(evlap.Scenario.load(lap_scenario_path), objective="lap")
        bad = sp.lower[None, :].repeat(2, axis=0)
        bad[1, 3] = np.nan
        with pytest.raises(ValueError, match="decision vector 1, component 3"):
            ev(bad)
        with pytest.raises(TypeError, match="float64"):
            ev(sp.lower[None, :].astype(np.float32))
        with pytest.raises(ValueError, match="dimensions"):
            ev(np.zeros((2, sp.dim + 1)))
        # Handed to a worker directly, the NaN is the worker's ValueError, not its crash.
        pids = [ray.get(w.info.remote())["pid"] for w in ev.workers]
        with pytest.raises(ray.exceptions.RayTaskError, match="not a finite number"):
            ray.get(ev.workers[0].score.remote(bad))
        assert [ray.get(w.info.remote())["pid"] for w in ev.workers] == pids
        costs, feasible, steps = ev(sp.lower[None, :].repeat(3, axis=0))
        assert len(costs) == 3 and steps > 0
    finally:
        ev.shutdown()


def test_robust_without_uncertainty_is_exit_2(lap_scenario_path, tmp_path):
    r = _cli("optimise", str(lap_scenario_path), "--evals", "50", "--robust",
             "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "[uncertainty]" in r.stderr
    r = _cli("optimise", str(lap_scenario_path), "--evals", "50", "--samples", "4")
    assert r.returncode == 2 and "need --robust" in r.stderr


def test_a_scenario_a_worker_cannot_load_is_a_clear_error(connected, tmp_path):
    from evlap.ray import WorkerError

    with pytest.raises(WorkerError, match="could not load .*nope.toml.*no such scenario file"):
        RayEvaluator(tmp_path / "nope.toml", {"objective": "lap"})


def test_a_malformed_address_is_exit_2(lap_scenario_path, tmp_path):
    r = _cli("optimise", str(lap_scenario_path), "--address", "nohost", "--evals", "50",
             "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "host:port" in r.stderr
