"""Searches spread over a Ray cluster: ``python -m evlap.ray optimise SCENARIO --address auto``.

The search's generation loop runs on the Ray driver: the Rust search (the same swarm, CMA-ES and
polish as ``evlap optimise``) calls back into Python for each generation's population through
the evaluator seam, and :class:`RayEvaluator` splits the population by index across Ray actors,
one per node, each holding the loaded scenario and racing its share with all the node's cores
(rayon). The shares come back in index order, so the result for a seed does not depend on the
number of workers. A worker that dies has its share raced again (Ray restarts the actor, on
another node if its node is gone, and retries its task; a share whose actor cannot be reached
is handed to another), so the run ends with the same result. The checkpoint is written on the
driver after every generation: a killed driver continues with ``--resume OUT``.

The scenario file (and its data files) must be at the same path on every node.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import sys
import time
from pathlib import Path
from typing import List, Optional

import numpy as np

import evlap

#: Exit code for bad input (a scenario, an option, an unreachable cluster), as the CLI's.
EXIT_INPUT = 2

#: The settings of a run kept in its run.json (``--resume`` continues with them).
RUN_KEYS = ("evals", "time_s", "seed", "population", "objective", "workers", "shifts",
            "target_knots", "cap_knots", "bound", "robust", "finish_prob", "samples",
            "robust_evals", "out_of_sample")


class WorkerError(RuntimeError):
    """A Ray worker could not be started (it could not load the scenario on its node)."""


class _Worker:
    """A Ray actor holding one loaded scenario; races shares of populations."""

    def __init__(self, scenario_path: str, space_options: dict):
        self.scenario = evlap.Scenario.load(scenario_path)
        self.space_options = space_options
        self.raced = 0

    def score(self, xs: np.ndarray):
        costs, feasible, steps = evlap.score(self.scenario, xs, **self.space_options)
        self.raced += len(xs)
        return costs, feasible, steps

    def info(self) -> dict:
        import ray

        return {
            "pid": os.getpid(),
            "node_id": ray.get_runtime_context().get_node_id(),
            "raced": self.raced,
        }


def _split(n: int, parts: int) -> List[slice]:
    """Contiguous index ranges of ``n`` candidates over ``parts`` workers (sizes differ by at
    most one)."""
    parts = max(1, min(parts, n))
    base, extra = divmod(n, parts)
    out, start = [], 0
    for i in range(parts):
        end = start + base + (1 if i < extra else 0)
        out.append(slice(start, end))
        start = end
    return out


class RayEvaluator:
    """An ``evlap.optimise`` evaluator that races each population on Ray actors, one per alive
    node (or ``workers`` of them, spread over the nodes)."""

    def __init__(self, scenario_path, space_options: Optional[dict] = None, workers: Optional[int] = None):
        import ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        self._ray = ray
        self.space_options = dict(space_options or {})
        nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
        if not nodes:
            raise RuntimeError("the Ray cluster has no alive node")
        count = workers or len(nodes)
        # num_cpus=0: the actor reserves no logical CPU (rayon inside it uses every core of its
        # node), so that a replacement finds room on any node. Pinned to its node: Ray restarts
        # a killed actor there; an actor whose node is gone is replaced on another (_replace).
        self._remote = ray.remote(max_restarts=-1, max_task_retries=-1, num_cpus=0)(_Worker)
        self._path = str(Path(scenario_path).resolve())
        self._affinity = NodeAffinitySchedulingStrategy
        self.workers = [
            self._remote.options(
                scheduling_strategy=NodeAffinitySchedulingStrategy(nodes[i % len(nodes)], soft=False)
            ).remote(self._path, self.space_options)
            for i in range(count)
        ]
        # Fail early, and clearly, when a worker cannot load the scenario (missing on its node,
        # say): the actor's creation fails with the worker's own error.
        try:
            ray.get([w.info.remote() for w in self.workers])
        except ray.exceptions.RayError as e:
            self.shutdown()
            lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
            cause = next((ln for ln in reversed(lines) if "Error:" in ln), lines[-1] if lines else "")
            raise WorkerError(f"a Ray worker could not load {self._path} (the scenario and its "
                              f"data files must be at the same path on every node): {cause}") from e
        space_keys = ("objective", "target_knots", "cap_knots", "shifts")
        self.dim = evlap.space(evlap.Scenario.load(self._path),
                               **{k: v for k, v in self.space_options.items()
                                  if k in space_keys}).dim
        self.generations = 0
        self.candidates = 0
        self.resent = 0
        self.bytes_out = 0
        self.bytes_back = 0
        #: Called with the generation's number once its shares are sent, before any is back
        #: (the tests kill a worker there).
        self.on_sent = None

    def __call__(self, xs: np.ndarray):
        ray = self._ray
        # A bad population is refused here, with the row and column at fault, before any of it
        # is sent (a worker would refuse it too, but from afar).
        xs = evlap._checked(xs, self.dim)
        n = len(xs)
        shares = _split(n, len(self.workers))
        pending = {}
        for i, s in enumerate(shares):
            part = np.ascontiguousarray(xs[s])
            self.bytes_out += part.nbytes
            pending[self.workers[i].score.remote(part)] = (i, i)
        if self.on_sent is not None:
            self.on_sent(self.generations)
        results = [None] * len(shares)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            ref = ready[0]
            share, worker = pending.pop(ref)
            try:
                costs, feasible, steps = ray.get(ref)
            except ray.exceptions.RayTaskError:
                raise  # the worker's own Python error: not a fault of the cluster
            except ray.exceptions.RayError:
                # The actor cannot be reached even after Ray's restarts and retries (its node is
                # gone): replace it on a live node and race the share there.
                self.resent += 1
                self._replace(worker)
                part = np.ascontiguousarray(xs[shares[share]])
                pending[self.workers[worker].score.remote(part)] = (share, worker)
                continue
            self.bytes_back += np.asarray(costs).nbytes + np.asarray(feasible).nbytes + 8
            results[share] = (costs, feasible, steps)
        self.generations += 1
        self.candidates += n
        costs = np.concatenate([r[0] for r in results])
        feasible = np.concatenate([r[1] for r in results])
        steps = sum(int(r[2]) for r in results)
        return costs, feasible, steps

    def _replace(self, worker: int):
        ray = self._ray
        try:
            ray.kill(self.workers[worker], no_restart=True)
        except Exception:
            pass
        alive = [n["NodeID"] for n in ray.nodes() if n.get("Alive")]
        if not alive:
            raise RuntimeError("the Ray cluster has no alive node left")
        self.workers[worker] = self._remote.options(
            scheduling_strategy=self._affinity(alive[worker % len(alive)], soft=True)
        ).remote(self._path, self.space_options)

    def workers_alive(self) -> int:
        """Workers that answer now."""
        alive = 0
        for w in self.workers:
            try:
                self._ray.get(w.info.remote(), timeout=5)
                alive += 1
            except Exception:
                pass
        return alive

    def shutdown(self):
        for w in self.workers:
            try:
                self._ray.kill(w, no_restart=True)
            except Exception:
                pass  # already gone


def parse_duration(s: str) -> float:
    """Seconds in ``90``, ``10m``, ``1h30m``, ``8h`` (as the CLI's ``--time``)."""
    s = s.strip()
    if re.fullmatch(r"\d+(\.\d+)?", s):
        return float(s)
    m = re.fullmatch(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", s)
    if not s or not m:
        raise argparse.ArgumentTypeError(f"{s!r} is not a duration such as 90, 10m, 1h30m or 8h")
    h, mi, se = (int(g) if g else 0 for g in m.groups())
    return h * 3600.0 + mi * 60.0 + se


def _reachable(address: str, timeout_s: float = 5.0) -> Optional[str]:
    """None if ``host:port`` accepts a TCP connection, else why not."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        return "the address must be host:port (or auto, or local)"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            return None
    except (OSError, ValueError) as e:
        return str(e)


def _mmss(t: float) -> str:
    if not np.isfinite(t):
        return "--:--"
    return f"{int(t // 60)}:{t % 60:04.1f}"


class _Line:
    """The progress line: phase, candidates, rate, best, workers in use."""

    def __init__(self, evals: Optional[int], evaluator: RayEvaluator, stream=sys.stderr,
                 robust_evals: Optional[int] = None):
        self.evals, self.ev, self.stream = evals, evaluator, stream
        self.robust_evals, self.robust_started = robust_evals, False
        self.last = 0.0

    def __call__(self, row: dict):
        now = time.monotonic()
        if row.get("search") == "robust" and not self.robust_started:
            # The robust search keeps its own count, from 0, against its own budget.
            self.robust_started, self.last = True, 0.0
            self.stream.write("\n")
        if now - self.last < 0.5 and row["phase"] != "done":
            return
        self.last = now
        total = self.robust_evals if self.robust_started else self.evals
        rate = row["evaluations"] / max(row["elapsed_s"], 1e-3)
        of = f"/{total}" if total else ""
        phase = f"robust {row['phase']}" if self.robust_started else row["phase"]
        flag = "" if row["best_feasible"] else " (infeasible)"
        self.stream.write(
            f"\r{phase:>8} {row['evaluations']}{of} cand {rate:.0f} cand/s "
            f"best {_mmss(row['best_cost_s'])}{flag} workers {len(self.ev.workers)}"
            f"{f' resent {self.ev.resent}' if self.ev.resent else ''}   "
        )
        self.stream.flush()


def optimise(args) -> int:
    import ray

    if args.resume:
        out = Path(args.resume)
        run = out / "run.json"
        if not run.exists():
            print(f"error: {out}: no run to resume (no run.json)", file=sys.stderr)
            return EXIT_INPUT
        saved = json.loads(run.read_text())
        for k in RUN_KEYS + ("scenario",):
            # A run.json of an earlier evlap lacks the later keys: their defaults then.
            if k in saved:
                setattr(args, k, saved[k])
    try:
        scenario = evlap.Scenario.load(args.scenario)
    except (FileNotFoundError, evlap.ScenarioError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INPUT
    if args.robust and not scenario.has_uncertainty:
        print(f"error: {args.scenario}: uncertainty: --robust needs an [uncertainty] table in "
              "the scenario", file=sys.stderr)
        return EXIT_INPUT
    if args.evals is None and args.time_s is None:
        print("error: give --evals or --time", file=sys.stderr)
        return EXIT_INPUT
    out = Path(args.resume or args.out or f"results/ray-optimise-{scenario.name}")
    if not args.resume and (out / "run.json").exists():
        print(f"error: {out} holds a run already: continue it with --resume {out}, "
              "or choose another --out", file=sys.stderr)
        return EXIT_INPUT
    if args.address not in ("auto", "local") and (why := _reachable(args.address)):
        print(f"error: the Ray cluster at {args.address} cannot be reached: {why}", file=sys.stderr)
        return EXIT_INPUT
    try:
        ray.init(address=None if args.address == "local" else args.address,
                 _node_ip_address=args.node_ip_address, include_dashboard=False,
                 log_to_driver=False, logging_level="ERROR")
    except (ConnectionError, RuntimeError, ValueError) as e:
        print(f"error: cannot join the Ray cluster at {args.address}: {e}", file=sys.stderr)
        return EXIT_INPUT
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not args.resume:
            run = {k: getattr(args, k) for k in RUN_KEYS}
            run["scenario"] = str(Path(args.scenario).resolve())
            (out / "run.json").write_text(json.dumps(run, indent=1))
        options = {"objective": args.objective, "target_knots": args.target_knots,
                   "cap_knots": args.cap_knots, "shifts": args.shifts}
        robust, rev = None, None
        try:
            ev = RayEvaluator(args.scenario, options, workers=args.workers)
            if args.robust:
                robust = {"finish_prob": args.finish_prob, "samples": args.samples,
                          "evals": args.robust_evals, "out_of_sample": args.out_of_sample}
                rev = RayEvaluator(args.scenario,
                                   {**options, "robust": evlap.robust_key(robust, args.seed)},
                                   workers=args.workers)
        except WorkerError as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_INPUT
        line = _Line(args.evals, ev, robust_evals=args.robust_evals if args.robust else None)
        t0 = time.monotonic()
        try:
            res = evlap.optimise(scenario, evals=args.evals, time_s=args.time_s, seed=args.seed,
                                 population=args.population, checkpoint_dir=out / "checkpoint",
                                 progress=line, evaluator=ev, bound=args.bound, robust=robust,
                                 robust_evaluator=rev, **options)
        except RuntimeError as e:
            # The search's own failure (no constant target makes the race count, say).
            print(f"\nerror: {e}", file=sys.stderr)
            return 1
        wall = time.monotonic() - t0
        sys.stderr.write("\n")
        res.write_strategy(out / "strategy.toml")
        summary = {
            "scenario": scenario.name,
            "seed": args.seed,
            "cost_s": res.cost_s,
            "feasible": res.feasible,
            "total_time_s": res.outcome["total_time_s"],
            "evaluations": res.evaluations,
            "x": res.x.tolist(),
            "workers": len(ev.workers),
            "generations_on_ray": ev.generations,
            "candidates_on_ray": ev.candidates,
            "shares_resent": ev.resent,
            "bytes_per_candidate_out": ev.bytes_out / max(ev.candidates, 1),
            "bytes_per_candidate_back": ev.bytes_back / max(ev.candidates, 1),
            "bound_s": res.bound_s,
            "wall_s": wall,
        }
        if res.robust is not None:
            rp = res.robust
            rp.write_strategy(out / "robust_strategy.toml")
            summary["robust"] = {
                "p_count": rp.p_count, "finish_prob": rp.finish_prob, "samples": rp.samples,
                "out_of_sample_cars": rp.out_of_sample_cars, "evaluations": rp.evaluations,
                "cost_s": rp.cost_s, "x": rp.x.tolist(),
                "deterministic": rp.deterministic, "robust": rp.robust,
                "candidates_on_ray": rev.candidates, "shares_resent": rev.resent,
                "bytes_per_candidate_out": rev.bytes_out / max(rev.candidates, 1),
            }
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(f"{scenario.name}: best {_mmss(res.outcome['total_time_s'])} "
              f"({res.outcome['total_time_s']:.1f} s, "
              f"{'counts' if res.feasible else 'does NOT count'}) after {res.evaluations} "
              f"candidates on {len(ev.workers)} workers in {wall:.1f} s")
        if res.robust is not None:
            for name in ("deterministic", "robust"):
                f = getattr(res.robust, name)
                print(f"  {name:<13} P(count) {100 * f['p_count']:5.1f} % on "
                      f"{res.robust.out_of_sample_cars} fresh cars "
                      f"(95 % interval {100 * f['p_count_ci'][0]:.1f}–"
                      f"{100 * f['p_count_ci'][1]:.1f} %), nominal {f['nominal_time_s']:.1f} s")
        print(f"wrote {out}")
        return 0
    finally:
        ray.shutdown()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m evlap.ray",
        description="evlap searches whose generations are raced on a Ray cluster.")
    sub = p.add_subparsers(dest="command", required=True)
    o = sub.add_parser("optimise", help="search the best strategy (as `evlap optimise`)",
                       description="Search the best strategy, each generation split across "
                       "Ray actors (one per node). Deterministic for a seed whatever the "
                       "number of workers; checkpoints on the driver after every generation.")
    o.add_argument("scenario", nargs="?", help="scenario TOML (same path on every node)")
    o.add_argument("--address", default="auto",
                   help="Ray cluster address (host:port, 'auto' for the running cluster, "
                   "'local' to start one in this process); default auto")
    o.add_argument("--node-ip-address", default=None,
                   help="this machine's address in the cluster, when Ray's guess is wrong "
                   "(a cluster on loopback addresses: 127.0.0.2, say)")
    o.add_argument("--time", dest="time_s", type=parse_duration, default=None,
                   help="wall-time budget (90, 10m, 8h)")
    o.add_argument("--evals", type=int, default=None, help="candidates to race")
    o.add_argument("--seed", type=int, default=1)
    o.add_argument("--population", type=int, default=48, help="particles per generation")
    o.add_argument("--objective", choices=["race", "lap"], default="race")
    o.add_argument("--shifts", choices=["per-gear", "global", "per-gear-climbs"],
                   default="per-gear",
                   help="shift thresholds to search: a pair per gear (default), one pair for "
                   "all gears, or per gear plus its own pair and highest gear on each of the "
                   "three steepest 250 m climbs (as evlap optimise --shifts)")
    o.add_argument("--target-knots", type=int, default=None,
                   help="target-speed knots (default 48 for the race, 24 for a lap)")
    o.add_argument("--cap-knots", type=int, default=None,
                   help="current-cap knots (0: none; default 24 for the race, 12 for a lap)")
    o.add_argument("--no-bound", dest="bound", action="store_false",
                   help="skip the lower bound and its seeds (a quicker start)")
    o.add_argument("--robust", action="store_true",
                   help="after the deterministic optimum, search a plan that counts on at "
                   "least --finish-prob of the scenario's sampled cars ([uncertainty]), each "
                   "candidate raced on the same --samples cars, on the cluster; both plans are "
                   "assessed on --out-of-sample fresh cars (robust_strategy.toml, summary.json's "
                   "robust table)")
    o.add_argument("--finish-prob", type=float, default=0.95,
                   help="share of the sampled cars on which the robust plan must count")
    o.add_argument("--samples", type=int, default=32,
                   help="sampled cars every candidate of the robust search meets")
    o.add_argument("--robust-evals", type=int, default=2000,
                   help="candidates of the robust search (each raced on --samples cars)")
    o.add_argument("--out-of-sample", type=int, default=2000,
                   help="fresh cars each plan is assessed on after the robust search")
    o.add_argument("--workers", type=int, default=None,
                   help="actors (default: one per alive node)")
    o.add_argument("--out", default=None, help="result folder (default results/ray-optimise-NAME)")
    o.add_argument("--resume", default=None, metavar="OUT",
                   help="continue the run in OUT from its checkpoint")
    args = p.parse_args(argv)
    if args.command == "optimise":
        if not args.scenario and not args.resume:
            p.error("optimise needs SCENARIO (or --resume OUT)")
        if args.evals is not None and args.evals < 1:
            p.error("--evals must be at least 1")
        if not 0.0 < args.finish_prob <= 1.0:
            p.error("--finish-prob must be in (0, 1]")
        for k in ("samples", "robust_evals", "out_of_sample", "population"):
            if getattr(args, k) < 1:
                p.error(f"--{k.replace('_', '-')} must be at least 1")
        if not args.robust and any(a.startswith(("--finish-prob", "--samples", "--robust-evals",
                                                 "--out-of-sample")) for a in (argv or sys.argv)):
            p.error("--finish-prob, --samples, --robust-evals and --out-of-sample need --robust")
        return optimise(args)
    return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
