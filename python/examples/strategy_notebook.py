# %% [markdown]
# # evlap from Python: a lap, a search, and its race
#
# A notebook-style script (cells marked `# %%`, as Jupyter, VS Code and jupytext read them).
# Run it from the repository's root: `python python/examples/strategy_notebook.py`.
# Writes `results/python-example/` (the strategy and, with matplotlib, a speed plot).

# %%
from pathlib import Path

import numpy as np

import evlap

sc = evlap.Scenario.load("scenarios/kv40-race.toml")
print(sc, f"lap {sc.lap_m:.1f} m, {sc.attacks} attacks")

# %% One lap at a constant 30 km/h target: the trace is a dict of numpy arrays.
lap = evlap.simulate(sc, target_speed_kmh=30)
print(f"lap time {lap.summary['lap_time_s']:.1f} s, {lap.summary['energy_wh']:.1f} Wh, "
      f"SOC {lap.summary['soc_start']:.2f} -> {lap.summary['soc_end']:.2f}")
print("top speed", lap["speed_mps"].max() * 3.6, "km/h in gear", int(lap["gear"][lap["speed_mps"].argmax()]))

# %% The same as a pandas DataFrame (when pandas is installed).
try:
    df = lap.to_pandas()
    print(df[["distance_m", "speed_mps", "battery_current_a", "soc"]].describe().round(2))
except ImportError:
    print("pandas is not installed: skipping the frame")

# %% A population of random strategies of the lap's decision space, raced in one batch.
sp = evlap.space(sc, objective="lap")
rng = np.random.default_rng(1)
xs = sp.lower + (sp.upper - sp.lower) * rng.random((32, sp.dim))
scores = evlap.evaluate(sc, xs, objective="lap")
print(f"{scores['feasible'].sum()} of 32 random strategies count; "
      f"best {scores['cost_s'].min():.1f} s")

# %% A small seeded search, as `evlap optimise` runs it (the lower bound first: its speed
# profile seeds the search and its time says how far from the best possible the result is).
def show(row):
    print(f"\r{row['phase']:>8} {row['evaluations']:5d} best {row['best_cost_s']:.1f} s", end="")

found = evlap.optimise(sc, evals=600, population=16, objective="lap", seed=1, progress=show)
print(f"\nbest lap {found.outcome['total_time_s']:.1f} s "
      f"({'counts' if found.feasible else 'does not count'}) after {found.evaluations} candidates")
if found.bound_s:
    print(f"lower bound {found.bound_s:.1f} s: the search is within "
          f"{100 * (found.cost_s / found.bound_s - 1):.1f} % of it")

# %% Race the strategy it found, as `evlap race --lap` would, and plot its speed.
out = Path("results/python-example")
out.mkdir(parents=True, exist_ok=True)
path = found.write_strategy(out / "strategy.toml")
r = evlap.race(sc, path, lap=True)
assert r.outcome["total_time_s"] == found.outcome["total_time_s"]
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = r.trace
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot(t["distance_m"] / 1000, t["speed_mps"] * 3.6, label="speed")
    ax.plot(t["distance_m"] / 1000, t["target_speed_mps"] * 3.6, label="target", lw=0.8)
    ax.set_xlabel("distance, km")
    ax.set_ylabel("km/h")
    ax.legend()
    fig.savefig(out / "speed.png", dpi=120, bbox_inches="tight")
    print("wrote", out / "speed.png")
except ImportError:
    print("matplotlib is not installed: skipping the plot")
print("wrote", path)
