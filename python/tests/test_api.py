"""The Python API against the Rust core: scenario loading and its errors, traces, evaluation,
the bound and the search."""

import threading

import numpy as np
import pytest

import evlap


@pytest.fixture(scope="module")
def lap_sc(lap_scenario_path):
    return evlap.Scenario.load(lap_scenario_path)


@pytest.fixture(scope="module")
def found(lap_sc):
    """A small seeded lap search (the reference for several tests)."""
    return evlap.optimise(lap_sc, evals=300, population=16, objective="lap", seed=3, bound=False)


def test_load_gives_the_scenario(lap_sc, lap_scenario_path):
    assert lap_sc.name == "ene1-suzuka"
    assert lap_sc.lap_m == pytest.approx(5802.88, abs=0.01)
    assert lap_sc.path == lap_scenario_path


def test_a_missing_scenario_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such scenario file"):
        evlap.Scenario.load(tmp_path / "nope.toml")


def test_an_invalid_scenario_names_its_file_and_field(tmp_path, lap_scenario_path):
    text = lap_scenario_path.read_text().replace("mass_kg = 77.48", "mass_kg = -3.0")
    assert "mass_kg = -3.0" in text
    bad = lap_scenario_path.parent / "_pytest_bad_mass.toml"
    bad.write_text(text)
    try:
        with pytest.raises(evlap.ScenarioError) as e:
            evlap.Scenario.load(bad)
    finally:
        bad.unlink()
    assert isinstance(e.value, ValueError)
    assert e.value.field == "vehicle.mass_kg"
    assert e.value.file.endswith("_pytest_bad_mass.toml")
    assert "vehicle.mass_kg" in str(e.value)


def test_an_unknown_field_is_a_scenario_error(tmp_path, lap_scenario_path):
    bad = lap_scenario_path.parent / "_pytest_unknown.toml"
    bad.write_text(lap_scenario_path.read_text().replace("[vehicle]", "[vehicle]\nwings = 2", 1))
    try:
        with pytest.raises(evlap.ScenarioError) as e:
            evlap.Scenario.load(bad)
    finally:
        bad.unlink()
    assert "wings" in str(e.value)


def test_simulate_gives_the_trace_columns(lap_sc):
    t = evlap.simulate(lap_sc, target_speed_kmh=25)
    assert list(t) == list(evlap.TRACE_COLUMNS)
    n = len(t["time_s"])
    assert n > 1000 and all(len(v) == n and v.dtype == np.float64 for v in t.values())
    # The lap is driven to its end, in time order, and the summary agrees with the trace.
    assert t["distance_m"][-1] == pytest.approx(lap_sc.lap_m, abs=0.5)
    assert np.all(np.diff(t["time_s"]) > 0)
    assert t.summary["lap_time_s"] == pytest.approx(t["time_s"][-1], abs=0.1)
    # The battery's charge: SOC falls by the charge drawn over the capacity.
    assert t["soc"][0] > t["soc"][-1]


def test_simulate_as_a_frame(lap_sc):
    pd = pytest.importorskip("pandas")
    df = evlap.simulate(lap_sc, target_speed_kmh=25, as_frame=True)
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == list(evlap.TRACE_COLUMNS)
    assert df.attrs["summary"]["status"] == "finished"


def test_a_bad_target_speed_is_a_value_error(lap_sc):
    with pytest.raises(ValueError, match="must be > 0"):
        evlap.simulate(lap_sc, target_speed_kmh=-1)


def test_the_found_strategy_races_back_bit_for_bit(lap_sc, found, tmp_path):
    path = found.write_strategy(tmp_path / "strategy.toml")
    r = evlap.race(lap_sc, path, lap=True)
    assert len(r.attacks) == 1
    assert r.outcome["total_time_s"] == found.outcome["total_time_s"]
    assert r.outcome["feasible"] == found.feasible
    assert r.trace["attack"][0] == 1
    # evaluate() scores the best vector as the search did.
    e = evlap.evaluate(lap_sc, found.x[None, :], objective="lap")
    assert e["cost_s"][0] == found.cost_s


def test_a_bad_strategy_file_is_a_scenario_error(lap_sc, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("nonsense = 1\n")
    with pytest.raises(evlap.ScenarioError) as e:
        evlap.race(lap_sc, p)
    assert e.value.file.endswith("s.toml")


def _population(sp, n, seed=0):
    rng = np.random.default_rng(seed)
    return sp.lower + (sp.upper - sp.lower) * rng.random((n, sp.dim))


def test_evaluate_returns_costs_and_outcomes(lap_sc):
    sp = evlap.space(lap_sc, objective="lap")
    xs = _population(sp, 6)
    r = evlap.evaluate(lap_sc, xs, objective="lap")
    assert r["cost_s"].shape == (6,) and r["feasible"].dtype == np.bool_
    assert r["steps"] > 0
    for c, t, f, v in zip(r["cost_s"], r["total_time_s"], r["feasible"], r["violation"]):
        # A race that counts costs its time; one that does not costs more and says why.
        assert (c == t) if f else (c > t and v)
    # A candidate's score does not depend on the rest of the batch.
    one = evlap.evaluate(lap_sc, xs[3:4].copy(), objective="lap")
    assert one["cost_s"][0] == r["cost_s"][3]


@pytest.mark.parametrize(
    "make, error, match",
    [
        (lambda sp: [[0.0] * sp.dim], TypeError, "numpy array"),
        (lambda sp: np.zeros((2, sp.dim), dtype=np.float32), TypeError, "float64"),
        (lambda sp: np.zeros(sp.dim), ValueError, "2-D"),
        (lambda sp: np.zeros((2, sp.dim + 1)), ValueError, "dimensions"),
        (lambda sp: np.where(np.arange(sp.dim) == 4, np.nan, sp.lower)[None, :], ValueError,
         "component 4: nan is not a finite number"),
        (lambda sp: (sp.upper + 1.0)[None, :], ValueError, "outside its bounds"),
    ],
)
def test_bad_decision_vectors_are_clear_errors(lap_sc, make, error, match):
    sp = evlap.space(lap_sc, objective="lap")
    with pytest.raises(error, match=match):
        evlap.evaluate(lap_sc, make(sp), objective="lap")


def test_score_wants_a_population(lap_sc):
    with pytest.raises(ValueError, match="2-D"):
        evlap.score(lap_sc, np.zeros(3), objective="lap")


def test_the_core_checks_arrays_too(lap_sc):
    sp = evlap.space(lap_sc, objective="lap")
    xs = sp.lower[None, :].copy()
    xs[0, 1] = np.nan
    with pytest.raises(ValueError, match="component 1"):
        evlap._evlap.evaluate(lap_sc, xs, "lap")
    with pytest.raises(TypeError):
        evlap._evlap.evaluate(lap_sc, xs.astype(np.float32), "lap")


def test_evaluate_releases_the_gil(lap_sc):
    sp = evlap.space(lap_sc, objective="lap")
    xs = _population(sp, 64)
    done = threading.Event()
    ticks = 0

    def work():
        evlap.evaluate(lap_sc, xs, objective="lap")
        done.set()

    th = threading.Thread(target=work)
    th.start()
    while not done.is_set():
        ticks += 1
    th.join()
    # With the GIL held for the whole batch this thread would not run until it ends.
    assert ticks > 10_000


def test_bound_is_below_the_found_lap(lap_sc, found):
    b = evlap.bound(lap_sc, objective="lap")
    assert b["status"] in ("solved", "almost_solved")
    assert b["time_s"] < found.outcome["total_time_s"]


def test_optimise_is_deterministic_and_reports_progress(lap_sc, found):
    rows = []
    again = evlap.optimise(lap_sc, evals=300, population=16, objective="lap", seed=3,
                           bound=False, progress=rows.append)
    assert again.cost_s == found.cost_s and np.array_equal(again.x, found.x)
    assert rows and rows[-1]["evaluations"] == again.evaluations
    assert [r["evaluations"] for r in rows] == sorted(r["evaluations"] for r in rows)
    assert all(a["best_cost_s"] >= b["best_cost_s"] for a, b in zip(rows, rows[1:]))
    assert {r["phase"] for r in rows} >= {"baseline", "swarm", "cmaes"}


def test_a_python_evaluator_gives_the_same_search(lap_sc, found):
    calls = []

    def ev(xs):
        calls.append(xs.shape)
        # Race the population in two halves, second first: the seam must not care.
        mid = len(xs) // 2
        b = evlap.score(lap_sc, xs[mid:], objective="lap")
        a = evlap.score(lap_sc, xs[:mid], objective="lap")
        return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]), a[2] + b[2]

    r = evlap.optimise(lap_sc, evals=300, population=16, objective="lap", seed=3, bound=False,
                       evaluator=ev)
    assert calls and all(s[1] == evlap.space(lap_sc, objective="lap").dim for s in calls)
    assert r.cost_s == found.cost_s and np.array_equal(r.x, found.x)
    assert r.evaluations == found.evaluations and r.steps == found.steps


def test_exceptions_in_callbacks_reach_the_caller(lap_sc):
    def boom(xs):
        raise KeyError("evaluator broke")

    with pytest.raises(KeyError, match="evaluator broke"):
        evlap.optimise(lap_sc, evals=100, population=8, objective="lap", bound=False,
                       evaluator=boom)

    def short(xs):
        return np.zeros(1), np.zeros(1, dtype=bool), 0

    with pytest.raises(RuntimeError, match="returned 1 costs"):
        evlap.optimise(lap_sc, evals=100, population=8, objective="lap", bound=False,
                       evaluator=short)

    def bad_progress(row):
        raise ZeroDivisionError("progress broke")

    with pytest.raises(ZeroDivisionError):
        evlap.optimise(lap_sc, evals=50, population=8, objective="lap", bound=False,
                       progress=bad_progress)


def test_a_checkpointed_run_resumes_to_the_same_result(lap_sc, found, tmp_path):
    ck = tmp_path / "ck"
    r = evlap.optimise(lap_sc, evals=300, population=16, objective="lap", seed=3, bound=False,
                       checkpoint_dir=ck)
    assert r.cost_s == found.cost_s
    assert any(ck.iterdir())
    # Run again on the finished checkpoints: it resumes in the polish and ends where it was.
    again = evlap.optimise(lap_sc, evals=300, population=16, objective="lap", seed=3,
                           bound=False, checkpoint_dir=ck)
    assert again.cost_s == r.cost_s


def test_bad_options_are_value_errors(lap_sc):
    with pytest.raises(ValueError, match="objective"):
        evlap.space(lap_sc, objective="sprint")
    with pytest.raises(ValueError, match="evals or time_s"):
        evlap.optimise(lap_sc)
    with pytest.raises(ValueError, match="population"):
        evlap.optimise(lap_sc, evals=10, population=2)


def test_the_example_notebook_runs(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    r = subprocess.run([sys.executable, str(root / "python/examples/strategy_notebook.py")],
                       cwd=root, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "best lap" in r.stdout and "wrote" in r.stdout
