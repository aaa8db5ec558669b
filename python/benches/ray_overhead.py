"""Benchmark (not a test): the Ray path's overhead against the in-process rayon batch, the
throughput with one and two worker processes, and the bytes sent per candidate.

    python python/benches/ray_overhead.py [--candidates 4096] [--repeats 3] [--objective lap]
                                          [--robust-samples K]

With ``--robust-samples K`` every candidate is raced on K sampled cars (the robust search's
objective, ``optimise(robust=...)``): the work per candidate grows K-fold, the bytes do not.

Starts its own two-node Ray cluster on loopback addresses (127.0.0.2 and 127.0.0.3, one logical
CPU each) and stops it at the end. Every figure is the median of ``--repeats`` generations,
measured in one run, interleaved (in process, one worker, two workers) so that a change in the
machine's load hits all three alike.
"""

import argparse
import os
import pickle
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import evlap

ROOT = Path(__file__).resolve().parents[2]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default=str(ROOT / "scenarios" / "kv40-race.toml"))
    p.add_argument("--objective", default="lap", choices=["lap", "race"])
    p.add_argument("--candidates", type=int, default=4096)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--robust-samples", type=int, default=0,
                   help="race each candidate on this many sampled cars (0: the nominal car)")
    a = p.parse_args()
    if a.candidates < 1 or a.repeats < 1 or a.robust_samples < 0:
        p.error("--candidates and --repeats must be at least 1, --robust-samples at least 0")

    import ray
    from evlap.ray import RayEvaluator

    sc = evlap.Scenario.load(a.scenario)
    opts = {"objective": a.objective}
    space_opts = dict(opts)
    if a.robust_samples:
        opts["robust"] = (0.95, a.robust_samples, 1)
    sp = evlap.space(sc, **space_opts)
    rng = np.random.default_rng(1)
    xs = sp.lower + (sp.upper - sp.lower) * rng.random((a.candidates, sp.dim))

    with socket.socket() as s:
        s.bind(("127.0.0.2", 0))
        port = s.getsockname()[1]
    # Without Ray's token authentication (as the tests' cluster, on loopback addresses only): a
    # token left in ~/.ray by an earlier local ray.init() would keep the second node out.
    os.environ["RAY_AUTH_MODE"] = "disabled"
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    ray_cli = str(Path(sys.executable).parent / "ray")
    try:
        subprocess.run([ray_cli, "start", "--head", "--node-ip-address", "127.0.0.2", "--port",
                        str(port), "--num-cpus", "1", "--include-dashboard=false",
                        "--disable-usage-stats"], env=env, check=True, capture_output=True)
        subprocess.run([ray_cli, "start", "--address", f"127.0.0.2:{port}", "--node-ip-address",
                        "127.0.0.3", "--num-cpus", "1", "--disable-usage-stats"], env=env,
                       check=True, capture_output=True)
        ray.init(address=f"127.0.0.2:{port}", _node_ip_address="127.0.0.2",
                 log_to_driver=False, logging_level="ERROR")
        one = RayEvaluator(a.scenario, opts, workers=1)
        two = RayEvaluator(a.scenario, opts, workers=2)
        # Warm-up (the workers' first batch), and the reference scores.
        ref = evlap.score(sc, xs[:64], **opts)
        for ev in (one, two):
            got = ev(xs[:64])
            assert np.array_equal(got[0], ref[0]) and got[2] == ref[2]
        times = {"in process": [], "ray, 1 worker": [], "ray, 2 workers": []}
        for _ in range(a.repeats):
            t = time.perf_counter()
            evlap.score(sc, xs, **opts)
            times["in process"].append(time.perf_counter() - t)
            for name, ev in (("ray, 1 worker", one), ("ray, 2 workers", two)):
                t = time.perf_counter()
                ev(xs)
                times[name].append(time.perf_counter() - t)
        med = {k: statistics.median(v) for k, v in times.items()}
        cars = f", each on {a.robust_samples} sampled cars" if a.robust_samples else ""
        print(f"{sc.name}, objective {a.objective}, {a.candidates} candidates of {sp.dim} "
              f"dimensions per generation{cars}, median of {a.repeats} ({os.cpu_count()} cores)")
        for k, v in med.items():
            print(f"  {k:15} {v:7.2f} s  {a.candidates / v:7.0f} cand/s  "
                  f"(runs: {', '.join(f'{x:.2f}' for x in times[k])})")
        base = med["in process"]
        print(f"  overhead of Ray, 1 worker against in process: {100 * (med['ray, 1 worker'] / base - 1):+.1f} %")
        print(f"  overhead of Ray, 2 workers against in process: {100 * (med['ray, 2 workers'] / base - 1):+.1f} %")
        share = np.ascontiguousarray(xs[: a.candidates // 2])
        sent = len(pickle.dumps(share, protocol=5)) / len(share)
        back = ref[0][:1].nbytes + ref[1][:1].nbytes
        print(f"  bytes per candidate: {sent:.1f} sent (pickled share of {len(share)}: "
              f"{sp.dim} float64 = {8 * sp.dim} B), {back} B back (cost f64 + feasible flag)")
        print(f"  counted by the evaluator: {two.bytes_out / two.candidates:.1f} B out, "
              f"{two.bytes_back / two.candidates:.2f} B back per candidate")
    finally:
        ray.shutdown()
        subprocess.run([ray_cli, "stop", "--force"], env=env, capture_output=True)


if __name__ == "__main__":
    main()
