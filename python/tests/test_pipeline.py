"""The package against the `evlap` command: `assess` gives `evlap assess --json`'s numbers,
`optimise` the result of `evlap optimise` with the same settings (the bound's seeds included);
and the robust search, in process and through a Python evaluator."""

import csv
import json
import math
import subprocess

import numpy as np
import pytest

import evlap

#: A constant plan for kv40's race: 50 km/h, the paper's 3000/1500 rpm in every gear, a 5.5 A
#: cap (the nominal car's race counts; the weaker sampled breakers and packs do not).
PLAN = """schema_version = 1
note = "pytest: constant 50 km/h, 5.5 A"

[shift]
up_rpm = [3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0]
down_rpm = [1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]

[target]
distance_m = [0.0, {lap}]
speed_mps = [13.88888888888889, 13.88888888888889]

[current_cap]
distance_m = [0.0, {lap}]
battery_current_a = [5.5, 5.5]
"""

CARS, SEED = 40, 3


@pytest.fixture(scope="module")
def race_sc(race_scenario_path):
    return evlap.Scenario.load(race_scenario_path)


@pytest.fixture(scope="module")
def plan_path(race_sc, tmp_path_factory):
    p = tmp_path_factory.mktemp("plan") / "plan.toml"
    p.write_text(PLAN.format(lap=race_sc.lap_m))
    return p


@pytest.fixture(scope="module")
def cli_assess(evlap_bin, race_scenario_path, plan_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("assess")
    r = subprocess.run([str(evlap_bin), "assess", str(race_scenario_path), "--strategy",
                        str(plan_path), "--samples", str(CARS), "--seed", str(SEED), "--json",
                        "--no-plots", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with open(out / "samples.csv") as f:
        rows = list(csv.DictReader(f))
    return json.loads(r.stdout), rows


def test_assess_gives_the_numbers_of_evlap_assess(race_sc, plan_path, cli_assess):
    want, rows = cli_assess
    a = evlap.assess(race_sc, plan_path, samples=CARS, seed=SEED)
    assert a.samples == CARS and a.seed == SEED
    assert a.p_count == want["p_count"] and list(a.p_count_ci) == want["p_count_ci"]
    assert a.failure_modes == want["failure_modes"]
    assert a.time_quantiles_s == want["time_quantiles_s"]
    assert a.drivers == want["drivers"] and a.steps == want["steps"]
    assert (a.inside_margin, a.outside_margin) == (want["inside_margin"], want["outside_margin"])
    # The mix this test is for: some races count, some do not.
    assert 0 < a.counted < CARS, a.failure_modes
    # The per-sample table is samples.csv, column for column.
    assert list(a.table) == list(rows[0])
    for name, col in a.table.items():
        assert len(col) == CARS
        for got, row in zip(col, rows):
            text = row[name]
            if name == "outcome":
                assert got == text
            elif name == "counts":
                assert bool(got) == (text == "true")
            elif text == "":
                assert math.isnan(got)
            else:
                assert got == float(text), name


def test_assess_takes_what_optimise_returns_and_gives_a_frame(race_sc, plan_path):
    pd = pytest.importorskip("pandas")
    by_path = evlap.assess(race_sc, plan_path, samples=12, seed=SEED)
    # The dict form (what a notebook keeps of a result), and the first 12 of a longer stream.
    by_dict = evlap.assess(race_sc, {"strategy_toml": plan_path.read_text()}, samples=12,
                           seed=SEED)
    assert by_dict.p_count == by_path.p_count and by_dict.steps == by_path.steps
    df = evlap.assess(race_sc, plan_path, samples=12, seed=SEED, as_frame=True)
    assert isinstance(df, pd.DataFrame) and len(df) == 12
    assert df["race_time_s"].to_numpy().tolist() == by_path.table["race_time_s"].tolist()
    assert df.attrs["p_count"] == by_path.p_count
    # Samples 12.. of the stream are the same cars whatever the run they are in.
    later = evlap.assess(race_sc, plan_path, samples=4, seed=SEED, first_index=8)
    assert later.table["race_time_s"].tolist() == by_path.table["race_time_s"][8:].tolist()


def test_assess_refuses_bad_input(race_sc, lap_scenario_path, plan_path):
    with pytest.raises(evlap.ScenarioError) as e:
        evlap.assess(evlap.Scenario.load(lap_scenario_path), plan_path, samples=4)
    assert e.value.field == "uncertainty"
    with pytest.raises(ValueError, match="samples"):
        evlap.assess(race_sc, plan_path, samples=0)
    with pytest.raises(TypeError, match="strategy must be"):
        evlap.assess(race_sc, 42, samples=4)
    with pytest.raises(evlap.ScenarioError):
        evlap.assess(race_sc, plan_path.parent / "missing.toml", samples=4)


def _body(toml_text):
    """A strategy file without its note (which names the program that wrote it)."""
    return [line for line in toml_text.splitlines() if not line.startswith("note")]


def test_optimise_is_the_pipeline_of_evlap_optimise(evlap_bin, lap_scenario_path, tmp_path):
    # The same settings: the plain bound (its seeds), no tightening (it sets only a gap stop).
    out = tmp_path / "o"
    r = subprocess.run([str(evlap_bin), "optimise", str(lap_scenario_path), "--objective", "lap",
                        "--evals", "300", "--population", "16", "--seed", "4",
                        "--bound-solves", "0", "--no-plots", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    want = json.loads((out / "summary.json").read_text())
    sc = evlap.Scenario.load(lap_scenario_path)
    got = evlap.optimise(sc, evals=300, population=16, objective="lap", seed=4)
    assert got.evaluations == want["evaluations"] and got.steps == want["simulated_steps"]
    assert got.outcome["total_time_s"] == want["race_time_s"]
    assert got.bound_s == want["bound_plain_s"]
    assert _body(got.strategy_toml) == _body((out / "best_strategy.toml").read_text())
    # Without the bound's seeds the search starts elsewhere, and ends elsewhere here.
    plain = evlap.optimise(sc, evals=300, population=16, objective="lap", seed=4, bound=False)
    assert plain.bound_s is None
    assert plain.steps != got.steps


ROBUST = {"samples": 3, "evals": 40, "out_of_sample": 12}
SMALL = dict(evals=120, population=8, objective="lap", seed=2, bound=False,
             target_knots=6, cap_knots=3)


@pytest.fixture(scope="module")
def robust_found(race_sc):
    return evlap.optimise(race_sc, robust=ROBUST, **SMALL)


def test_the_robust_search_meets_its_sampled_cars(race_sc, robust_found):
    rp = robust_found.robust
    assert rp.samples == 3 and rp.out_of_sample_cars == 12 and 0 < rp.evaluations <= 40
    assert {"baseline", "swarm"} <= {r["phase"] for r in robust_found.convergence}
    # The robust search keeps its own log.
    assert rp.convergence and rp.convergence[-1]["evaluations"] == rp.evaluations
    # Its cost is the finish_prob quantile of the plan's races on the 3 cars: with 0.95, the
    # worst of them; evaluate() with the same cars gives it back.
    key = evlap.robust_key(ROBUST, SMALL["seed"])
    opts = {k: SMALL[k] for k in ("objective", "target_knots", "cap_knots")}
    e = evlap.evaluate(race_sc, rp.x[None, :], robust=key, **opts)
    assert e["cost_s"][0] == rp.cost_s
    per_car = [evlap.evaluate(race_sc, rp.x[None, :], robust=(1.0 / 3.0 * k, 3, SMALL["seed"]),
                              **opts)["cost_s"][0] for k in (1, 2, 3)]
    assert per_car == sorted(per_car) and per_car[-1] == rp.cost_s
    for plan in (rp.deterministic, rp.robust):
        assert 0.0 <= plan["p_count"] <= 1.0 and plan["nominal_time_s"] > 0
    # assess() takes the plan as optimise() returns it, and races it under the race rules (as
    # `evlap assess`): a one-lap plan is refused by its field.
    with pytest.raises(evlap.ScenarioError) as e:
        evlap.assess(race_sc, rp, samples=4, seed=SEED)
    assert e.value.field == "attacks"


def test_a_python_robust_evaluator_gives_the_same_plan(race_sc, robust_found):
    key = evlap.robust_key(ROBUST, SMALL["seed"])
    opts = {k: SMALL[k] for k in ("objective", "target_knots", "cap_knots")}
    calls = []

    def ev(xs):
        calls.append(len(xs))
        mid = len(xs) // 2
        b = evlap.score(race_sc, xs[mid:], robust=key, **opts)
        a = evlap.score(race_sc, xs[:mid], robust=key, **opts)
        return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]), a[2] + b[2]

    r = evlap.optimise(race_sc, robust=ROBUST, robust_evaluator=ev, **SMALL)
    assert calls
    assert r.robust.cost_s == robust_found.robust.cost_s
    assert np.array_equal(r.robust.x, robust_found.robust.x)
    assert r.robust.steps == robust_found.robust.steps


def test_robust_refuses_bad_settings(race_sc, lap_scenario_path):
    with pytest.raises(evlap.ScenarioError) as e:
        evlap.optimise(evlap.Scenario.load(lap_scenario_path), robust=ROBUST, **SMALL)
    assert e.value.field == "uncertainty"
    with pytest.raises(ValueError, match="unknown"):
        evlap.optimise(race_sc, robust={"cars": 3}, **SMALL)
    sp = evlap.space(race_sc, objective="lap", target_knots=6, cap_knots=3)
    with pytest.raises(ValueError, match="finish_prob"):
        evlap.evaluate(race_sc, sp.lower[None, :], objective="lap", target_knots=6, cap_knots=3,
                       robust=(1.5, 3, 1))


def test_the_climbs_shift_space_is_offered(race_sc):
    per_gear = evlap.space(race_sc, objective="lap", shifts="per-gear")
    climbs = evlap.space(race_sc, objective="lap", shifts="per-gear-climbs")
    # Per climb: its up and down thresholds and its highest gear.
    assert climbs.dim == per_gear.dim + 3 * 3
    with pytest.raises(ValueError, match="per-gear-climbs"):
        evlap.space(race_sc, shifts="sections")
