"""evlap from Python: the Rust energy-strategy optimiser for electric eco-racing cars.

>>> import evlap
>>> sc = evlap.Scenario.load("scenarios/kv40-race.toml")
>>> lap = evlap.simulate(sc, target_speed_kmh=25)          # a dict of numpy arrays
>>> lap["speed_mps"].max(), lap.summary["lap_time_s"]
>>> lap.to_pandas()                                         # with pandas installed

The core (``evlap._evlap``) is compiled Rust; everything that races a population does so in the
batch simulator with the GIL released. ``python -m evlap.ray optimise`` spreads a search over a
Ray cluster (see ``evlap.ray``).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from . import _evlap
from ._evlap import TRACE_COLUMNS, Scenario, ScenarioError

__all__ = [
    "Scenario",
    "ScenarioError",
    "TRACE_COLUMNS",
    "Trace",
    "Race",
    "Space",
    "Optimised",
    "RobustPlan",
    "Assessment",
    "simulate",
    "race",
    "space",
    "evaluate",
    "bound",
    "optimise",
    "assess",
    "score",
]

__version__ = "0.1.0"


def _pandas():
    try:
        import pandas
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("to_pandas() needs pandas: pip install pandas") from e
    return pandas


class Trace(dict):
    """A trace: a dict of float64 numpy arrays keyed by ``trace.csv``'s column names
    (``time_s``, ``distance_m``, ``speed_mps``, …), with the lap's ``summary`` (a dict)."""

    def __init__(self, columns: Dict[str, np.ndarray], summary: Optional[dict] = None):
        super().__init__(columns)
        self.summary = summary or {}

    def to_pandas(self):
        """The trace as a pandas DataFrame (one column per key; ``summary`` in ``attrs``)."""
        df = _pandas().DataFrame(dict(self))
        df.attrs["summary"] = self.summary
        return df


@dataclass
class Race:
    """A race: one :class:`Trace` per attack run, and the outcome (``total_time_s``,
    ``feasible``, ``violation_text``, ``energy_wh``, ``attacks``: per-attack summaries)."""

    attacks: List[Trace]
    outcome: dict

    @property
    def trace(self) -> Trace:
        """The attacks' traces end to end, with an ``attack`` column (1-based)."""
        cols = {k: np.concatenate([t[k] for t in self.attacks]) for k in TRACE_COLUMNS}
        cols["attack"] = np.concatenate(
            [np.full(len(t["time_s"]), i + 1, dtype=np.int64) for i, t in enumerate(self.attacks)]
        )
        return Trace(cols, self.outcome)

    def to_pandas(self):
        """The whole race as one DataFrame (with the ``attack`` column)."""
        return self.trace.to_pandas()


def simulate(
    scenario: Scenario,
    target_speed_kmh: Optional[float] = None,
    strategy_path: Optional[str] = None,
    attack: int = 1,
    as_frame: bool = False,
):
    """One lap with a full trace, as ``evlap simulate``: the scenario's strategy, a constant
    ``target_speed_kmh``, or attack ``attack`` (1-based) of a strategy file.

    Returns a :class:`Trace` (or a pandas DataFrame with ``as_frame=True``)."""
    cols, summary = _evlap.simulate(
        scenario, target_speed_kmh, None if strategy_path is None else str(strategy_path), attack
    )
    t = Trace(cols, json.loads(summary))
    return t.to_pandas() if as_frame else t


def race(scenario: Scenario, strategy_path, lap: bool = False, as_frame: bool = False):
    """The race (or one lap with ``lap=True``) of a strategy file, as ``evlap race``.

    Returns a :class:`Race` (or one pandas DataFrame of the whole race with ``as_frame=True``).
    A bad strategy file raises :class:`ScenarioError`."""
    traces, outcome = _evlap.race(scenario, str(strategy_path), lap)
    out = json.loads(outcome)
    r = Race([Trace(t, a) for t, a in zip(traces, out["attacks"])], out)
    return r.to_pandas() if as_frame else r


@dataclass(frozen=True)
class Space:
    """A decision space: its dimension and the bounds of each component."""

    dim: int
    lower: np.ndarray
    upper: np.ndarray


def space(
    scenario: Scenario,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
) -> Space:
    """The decision space of ``evlap optimise`` (race: 48 target-speed knots, 24 current-cap
    knots, thresholds per gear, per-attack scales; lap: 24 and 12 knots)."""
    dim, lo, hi = _evlap.space(scenario, objective, target_knots, cap_knots, shifts)
    return Space(dim, lo, hi)


def _checked(decision_vectors, dim: int) -> np.ndarray:
    xs = decision_vectors
    if not isinstance(xs, np.ndarray):
        raise TypeError(f"decision_vectors must be a numpy array, got {type(xs).__name__}")
    if xs.dtype != np.float64:
        raise TypeError(f"decision_vectors must be float64, got {xs.dtype}")
    if xs.ndim != 2:
        raise ValueError(f"decision_vectors must be 2-D (n, {dim}), got shape {xs.shape}")
    if xs.shape[1] != dim:
        raise ValueError(
            f"decision_vectors have {xs.shape[1]} columns; this space has {dim} dimensions"
        )
    bad = np.argwhere(~np.isfinite(xs))
    if len(bad):
        i, j = bad[0]
        raise ValueError(f"decision vector {i}, component {j}: {xs[i, j]} is not a finite number")
    return np.ascontiguousarray(xs)


def evaluate(
    scenario: Scenario,
    decision_vectors: np.ndarray,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
    robust: Optional[tuple] = None,
) -> Dict[str, Any]:
    """Races a population of decision vectors of :func:`space` in the batch simulator, with the
    GIL released.

    ``decision_vectors`` is an ``(n, dim)`` float64 array, every value finite and inside the
    space's bounds (else ``TypeError`` for the type or dtype, ``ValueError`` for the shape, a NaN
    or a value out of bounds). Returns a dict: ``cost_s``, ``total_time_s``, ``energy_wh``,
    ``soc_end`` (float arrays), ``feasible`` (bool array), ``violation`` (list, None where the
    race counts) and ``steps``.

    With ``robust=(finish_prob, samples, seed)`` each candidate races the ``samples`` cars of the
    scenario's ``[uncertainty]`` drawn from stream ``seed``, and costs the ``finish_prob``
    quantile of their race costs (the objective of ``optimise(robust=...)``)."""
    sp = space(scenario, objective, target_knots, cap_knots, shifts)
    xs = _checked(decision_vectors, sp.dim)
    return _evlap.evaluate(scenario, xs, objective, target_knots, cap_knots, shifts, robust)


def bound(
    scenario: Scenario,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
) -> dict:
    """The convex lower bound on the race (or lap) time, valid for every strategy of the space:
    ``{"status": …, "time_s": … or None, "grid_step_m": …}``."""
    return json.loads(_evlap.bound(scenario, objective, target_knots, cap_knots, shifts))


@dataclass
class Optimised:
    """What :func:`optimise` found: the best decision vector ``x``, its ``cost_s``, whether it
    ``feasible`` (counts), the ``outcome`` of its race, the ``strategy_toml`` (for ``evlap race``
    and ``evlap card``), the ``evaluations``, the ``convergence`` rows, the lower bound
    ``bound_s`` (None without ``bound``), and with ``robust=`` the :class:`RobustPlan`."""

    x: np.ndarray
    cost_s: float
    feasible: bool
    evaluations: int
    steps: int
    outcome: dict
    strategy_toml: str
    convergence: List[dict] = field(repr=False)
    swarm_stop: str = ""
    baseline_target_kmh: float = float("nan")
    bound_s: Optional[float] = None
    robust: Optional["RobustPlan"] = None

    def write_strategy(self, path) -> Path:
        """Writes the strategy file (TOML) and returns its path."""
        p = Path(path)
        p.write_text(self.strategy_toml)
        return p

    def convergence_frame(self):
        """The convergence log as a pandas DataFrame."""
        return _pandas().DataFrame(self.convergence)


@dataclass
class RobustPlan:
    """The robust search's plan (``optimise(robust=...)``, ``evlap optimise --robust``): its
    decision vector ``x``, ``cost_s`` (the ``finish_prob`` quantile of its race costs on the
    ``samples`` cars), ``strategy_toml``, and both plans assessed on ``out_of_sample_cars``
    fresh cars: ``deterministic`` and ``robust`` (each ``p_count``, ``p_count_ci``, ``p50_s``,
    ``p95_s``, ``nominal_time_s``, ``failure_modes``, ``drivers``)."""

    x: np.ndarray
    cost_s: float
    feasible: bool
    evaluations: int
    steps: int
    strategy_toml: str
    finish_prob: float
    samples: int
    out_of_sample_cars: int
    deterministic: dict
    robust: dict
    convergence: List[dict] = field(repr=False, default_factory=list)

    @property
    def p_count(self) -> float:
        """The robust plan's out-of-sample probability that its race counts."""
        return self.robust["p_count"]

    def write_strategy(self, path) -> Path:
        """Writes the robust plan's strategy file (TOML) and returns its path."""
        p = Path(path)
        p.write_text(self.strategy_toml)
        return p


#: ``optimise(robust=...)``'s defaults, those of ``evlap optimise --robust``.
ROBUST_DEFAULTS = {"finish_prob": 0.95, "samples": 32, "evals": 2000, "out_of_sample": 2000}


def optimise(
    scenario: Scenario,
    evals: Optional[int] = None,
    time_s: Optional[float] = None,
    seed: int = 1,
    population: int = 48,
    checkpoint_dir=None,
    progress: Optional[Callable[[dict], None]] = None,
    evaluator: Optional[Callable[[np.ndarray], tuple]] = None,
    objective: str = "race",
    target_knots: Optional[int] = None,
    cap_knots: Optional[int] = None,
    shifts: str = "per-gear",
    bound: bool = True,
    robust: Optional[dict] = None,
    robust_evaluator: Optional[Callable[[np.ndarray], tuple]] = None,
) -> Optimised:
    """The optimisation of ``evlap optimise``: the constant-target baseline, seeds from the lower
    bound's speed profile (``bound=False`` skips the bound and its seeds), the threshold grid,
    the particle swarm, the CMA-ES, the Nelder–Mead polish and a scalar re-run of the best.

    Give ``evals`` (candidates) and/or ``time_s`` (the whole run's, the bound included).
    ``progress(row)`` is called after every batch with ``evaluations``, ``best_cost_s``,
    ``best_feasible``, ``phase``, ``elapsed_s``. With ``checkpoint_dir``, the run checkpoints
    after every generation and resumes from the checkpoints it finds there (with an evaluation
    budget, to the same result). ``evaluator``, when given, races every generation of the swarm,
    the CMA-ES and the polish: it takes an ``(n, dim)`` float64 array and returns ``(costs,
    feasible, steps)`` (``evlap.ray`` gives one that spreads them over a Ray cluster).
    Deterministic for a seed: the same result as ``evlap optimise`` with the same settings.

    ``robust={"finish_prob": 0.95, "samples": 32, "evals": 2000, "out_of_sample": 2000}`` (any
    subset; these are the defaults, those of ``evlap optimise --robust``) then searches, from the
    optimum, a plan that counts on ``finish_prob`` of the scenario's sampled cars, and assesses
    both plans on fresh cars: ``Optimised.robust``. Its generations are raced by
    ``robust_evaluator`` if given (which must race the robust objective, as
    ``score(..., robust=robust_key(robust, seed))`` does), else in process; its checkpoints
    go to ``checkpoint_dir + "_robust"``, and its progress rows carry ``"search": "robust"``."""
    opts = dict(objective=objective, target_knots=target_knots, cap_knots=cap_knots,
                shifts=shifts)
    r = None
    if robust is not None:
        unknown = set(robust) - set(ROBUST_DEFAULTS)
        if unknown:
            raise ValueError(f"robust: unknown settings {sorted(unknown)}; "
                             f"known: {sorted(ROBUST_DEFAULTS)}")
        r = {**ROBUST_DEFAULTS, **robust}
        if not scenario.has_uncertainty:
            # Refused before the deterministic search, not after it.
            e = ScenarioError(f"{scenario.path}: uncertainty: the scenario has no [uncertainty] "
                              "table to sample (robust=... needs one)")
            e.file, e.field = str(scenario.path), "uncertainty"
            e.message = "the scenario has no [uncertainty] table to sample"
            raise e
    out = json.loads(
        _evlap.optimise(
            scenario,
            evals,
            time_s,
            seed,
            population,
            None if checkpoint_dir is None else str(checkpoint_dir),
            progress,
            evaluator,
            objective,
            target_knots,
            cap_knots,
            shifts,
            bound,
        )
    )
    found = Optimised(
        x=np.asarray(out["x"], dtype=np.float64),
        cost_s=out["cost_s"],
        feasible=out["feasible"],
        evaluations=out["evaluations"],
        steps=out["steps"],
        outcome=out["outcome"],
        strategy_toml=out["strategy_toml"],
        convergence=out["convergence"],
        swarm_stop=out["swarm_stop"],
        baseline_target_kmh=out["baseline_target_kmh"],
        bound_s=out["bound_s"],
    )
    if r is not None:
        rp = json.loads(
            _evlap.robust_search(
                scenario,
                found.x.tolist(),
                float(r["finish_prob"]),
                int(r["samples"]),
                int(r["evals"]),
                seed,
                population,
                None if checkpoint_dir is None else str(checkpoint_dir) + "_robust",
                None if progress is None else (lambda row: progress({**row, "search": "robust"})),
                robust_evaluator,
                int(r["out_of_sample"]),
                **opts,
            )
        )
        rp["x"] = np.asarray(rp["x"], dtype=np.float64)
        found.robust = RobustPlan(**rp)
    return found


def robust_key(robust: dict, seed: int) -> tuple:
    """The ``robust=`` argument of :func:`evaluate` / :func:`score` that races the objective of
    ``optimise(robust=robust, seed=seed)``'s robust search."""
    r = {**ROBUST_DEFAULTS, **robust}
    return (float(r["finish_prob"]), int(r["samples"]), int(seed))


@dataclass
class Assessment:
    """A plan raced on sampled cars (:func:`assess`, ``evlap assess``): ``p_count`` (the share of
    races that count) with its Wilson 95 % interval ``p_count_ci``, ``failure_modes`` (races
    that do not count, by mode), ``time_quantiles_s`` (``p5``, ``p50``, ``p95`` of the races
    that count), ``drivers`` (the sampled parameters ranked by how strongly they drive failure),
    the margins and ``steps``, as assess.json; and ``table``, samples.csv as a dict of numpy
    arrays (one entry per sample: ``sample``, each sampled parameter, ``outcome``, ``counts``,
    ``race_time_s``, ``max_breaker_heat``, ``attackN_time_s``, NaN for an attack not run)."""

    samples: int
    seed: int
    first_index: int
    counted: int
    p_count: float
    p_count_ci: tuple
    failure_modes: Dict[str, int]
    time_quantiles_s: Dict[str, float]
    inside_margin: int
    outside_margin: int
    counted_outside_margin: int
    margin: float
    drivers: List[dict]
    steps: int
    table: Dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    def to_pandas(self):
        """The per-sample table as a pandas DataFrame (the assessment's figures in ``attrs``)."""
        df = _pandas().DataFrame(self.table)
        df.attrs["p_count"] = self.p_count
        df.attrs["p_count_ci"] = self.p_count_ci
        df.attrs["failure_modes"] = self.failure_modes
        df.attrs["time_quantiles_s"] = self.time_quantiles_s
        return df


def _strategy_file(strategy, stack) -> str:
    """A path to the strategy: the path given, or a temporary file holding the TOML of an
    :class:`Optimised` / :class:`RobustPlan`, or of a dict with ``strategy_toml``."""
    if isinstance(strategy, (str, os.PathLike)):
        return str(strategy)
    text = getattr(strategy, "strategy_toml", None)
    if text is None and isinstance(strategy, dict):
        text = strategy.get("strategy_toml")
    if not isinstance(text, str):
        raise TypeError("strategy must be a path, what optimise() returns, or a dict with "
                        f"'strategy_toml'; got {type(strategy).__name__}")
    d = stack.enter_context(tempfile.TemporaryDirectory(prefix="evlap-"))
    p = Path(d) / "strategy.toml"
    p.write_text(text)
    return str(p)


def assess(
    scenario: Scenario,
    strategy,
    samples: int = 2000,
    seed: int = 1,
    first_index: int = 0,
    as_frame: bool = False,
):
    """Races a plan on ``samples`` cars drawn from the scenario's ``[uncertainty]`` (breaker,
    cells, start SOC, ambient temperature, mass, C_rr, C_d·A, wind per attack, driver) under the
    race rules, in the batch simulator with the GIL released, as ``evlap assess``: the same
    numbers for the same seed. Sample ``i`` of seed ``s`` is the same car on any number of
    threads, and ``first_index`` starts further along the stream.

    ``strategy`` is a strategy file's path, what :func:`optimise` returns (or its ``robust``
    plan), or a dict with ``strategy_toml``. Returns an :class:`Assessment` (with
    ``as_frame=True``, its table as a pandas DataFrame). A scenario without ``[uncertainty]`` or
    a bad strategy file raises :class:`ScenarioError`."""
    import contextlib

    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise ValueError(f"samples must be a whole number ≥ 1, got {samples!r}")
    with contextlib.ExitStack() as stack:
        path = _strategy_file(strategy, stack)
        text, table = _evlap.assess(scenario, path, samples, seed, first_index)
    a = json.loads(text)
    a["p_count_ci"] = tuple(a["p_count_ci"])
    table["outcome"] = np.asarray(table["outcome"], dtype=str)
    res = Assessment(**a, table=table)
    return res.to_pandas() if as_frame else res


def score(scenario: Scenario, xs: np.ndarray, **space_options) -> tuple:
    """``(costs, feasible, steps)`` of a population, as an ``optimise`` evaluator returns them
    (the in-process batch simulator; Ray workers call this on their share). ``space_options``:
    ``objective``, ``target_knots``, ``cap_knots``, ``shifts`` and ``robust`` as
    :func:`evaluate`'s; the core checks the array (2-D float64, finite, in the bounds)."""
    xs = np.ascontiguousarray(xs, dtype=np.float64)
    if xs.ndim != 2:
        raise ValueError(f"a population must be 2-D (n, dim), got shape {xs.shape}")
    r = _evlap.evaluate(scenario, xs, **space_options)
    return r["cost_s"], r["feasible"], r["steps"]
