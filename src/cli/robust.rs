//! `evlap optimise --robust`: a plan that finishes with a stated probability on the car's
//! uncertainty, searched after the deterministic optimum and assessed beside it out of sample.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use evlap::io::results::write_atomic;
use evlap::io::strategy_file::strategy_toml;
use evlap::io::{InputError, Scenario};
pub use evlap::opt::assess::OUT_OF_SAMPLE_CARS;
use evlap::opt::assess::{
    Assessment, OUT_OF_SAMPLE_INDEX, Robust, assess, robust_seeds, sample_cars,
};
use evlap::opt::search::{SearchSettings, search};
use evlap::opt::strategy::{RaceStrategy, StrategySpace};
use evlap::sim::race::RaceRules;

use super::common::{self, Bar};

/// The robust search's settings, kept in run.json.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustSettings {
    /// Share of races that must count.
    pub finish_prob: f64,
    /// Sampled cars every candidate meets.
    pub samples: usize,
    /// Candidates of the robust search.
    pub evals: u64,
}

/// One plan's out-of-sample figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlanFigures {
    /// P(count).
    pub p_count: f64,
    /// Its Wilson 95 % interval.
    pub p_count_ci: [f64; 2],
    /// Median race time of the races that count, s.
    pub p50_s: f64,
    /// 95 % race time of the races that count, s.
    pub p95_s: f64,
    /// Race time on the nominal car, s (and whether it counts there).
    pub nominal_time_s: f64,
    /// Failure modes.
    pub failure_modes: std::collections::BTreeMap<String, usize>,
    /// The three strongest failure drivers.
    pub drivers: Vec<String>,
}

/// `summary.json`'s `robust` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustSummary {
    /// The robust plan's out-of-sample P(count).
    pub p_count: f64,
    /// What the driver should watch (the robust plan's two strongest failure drivers).
    pub watch: Vec<String>,
    /// Required share of races that count.
    pub finish_prob: f64,
    /// Cars each candidate met.
    pub samples: usize,
    /// Fresh cars each plan was assessed on.
    pub out_of_sample_cars: usize,
    /// Candidates evaluated by the robust search.
    pub evaluations: u64,
    /// Lanes' steps per second of the robust search (candidates × cars in the batch simulator).
    pub steps_per_s: f64,
    /// The deterministic optimum, out of sample.
    pub deterministic: PlanFigures,
    /// The robust plan, out of sample.
    pub robust: PlanFigures,
}

fn figures(a: &Assessment, nominal_time_s: f64) -> PlanFigures {
    PlanFigures {
        p_count: a.p_count,
        p_count_ci: a.p_count_ci,
        p50_s: a.time_quantiles_s.p50,
        p95_s: a.time_quantiles_s.p95,
        nominal_time_s,
        failure_modes: a.failure_modes.clone(),
        drivers: watch(a, 3),
    }
}

/// The `n` strongest failure drivers as short phrases ("breaker_ultimate_trip_multiple low:
/// 62 % → 3 % of races fail across its deciles").
pub fn watch(a: &Assessment, n: usize) -> Vec<String> {
    a.drivers
        .iter()
        .filter(|d| d.spread > 0.0)
        .take(n)
        .map(|d| {
            let (first, last) = (d.decile_failure_rate[0], d.decile_failure_rate[9]);
            format!(
                "{} {}: {:.0} % of races fail in its lowest decile, {:.0} % in its highest",
                d.parameter,
                d.fails_when,
                100.0 * first,
                100.0 * last
            )
        })
        .collect()
}

/// Searches the robust plan from the deterministic optimum `det`, assesses both out of sample,
/// writes robust_strategy.toml into `out`, and returns the summary's `robust` table.
#[allow(clippy::too_many_arguments)]
pub fn run(
    sc: &Scenario,
    rules: &RaceRules,
    space: StrategySpace,
    det: &RaceStrategy,
    r: &RobustSettings,
    seed: u64,
    population: usize,
    out: &Path,
) -> anyhow::Result<RobustSummary> {
    let u = sc.uncertainty.clone().ok_or_else(|| {
        InputError::at(
            &sc.path,
            "uncertainty",
            "--robust needs an [uncertainty] table in the scenario",
        )
    })?;
    let (_, cars) = sample_cars(&u, &sc.car, rules, seed, 0, r.samples);
    let bar = Bar::new(Some(r.evals), None, None);
    let mut problem = common::race_problem(sc, *rules, space, &bar);
    problem.robust = Some(Robust {
        cars,
        finish_prob: r.finish_prob,
    });
    problem.set_phase("robust");
    let seeds = robust_seeds(&problem.space, det);
    let settings = SearchSettings {
        population,
        checkpoint_dir: Some(out.join("checkpoint_robust")),
        ..SearchSettings::evaluations(seed, r.evals)
    };
    let t0 = std::time::Instant::now();
    let result = search(&problem, &seeds, &settings)?;
    bar.finish();
    let elapsed = result.log.elapsed_before_s + t0.elapsed().as_secs_f64();
    let best = result
        .log
        .best
        .clone()
        .context("the robust search evaluated nothing")?;
    let robust = problem.space.decode(&best.x);
    write_atomic(
        &out.join("robust_strategy.toml"),
        strategy_toml(
            &robust,
            &format!(
                "evlap optimise --robust --finish-prob {} --samples {} --seed {seed} on {}",
                r.finish_prob, r.samples, sc.file.name
            ),
        )
        .as_bytes(),
    )?;
    // Both plans on the same fresh cars, which the search never saw.
    let kernel = sc.kernel();
    let oos = |s: &RaceStrategy| {
        assess(
            &sc.car,
            &sc.track,
            &kernel,
            rules,
            &u,
            s,
            seed,
            OUT_OF_SAMPLE_INDEX,
            OUT_OF_SAMPLE_CARS,
            1000,
            &|_| {},
        )
    };
    let nominal = |s: &RaceStrategy| {
        evlap::sim::race::run_race(
            &sc.car,
            &sc.track,
            &kernel,
            &sc.car.params,
            &s.attack_strategies(),
            rules,
        )
        .1
        .total_time_s
    };
    let (det_a, _) = oos(det)?;
    let (rob_a, _) = oos(&robust)?;
    Ok(RobustSummary {
        p_count: rob_a.p_count,
        watch: watch(&rob_a, 2),
        finish_prob: r.finish_prob,
        samples: r.samples,
        out_of_sample_cars: OUT_OF_SAMPLE_CARS,
        evaluations: result.log.evaluations,
        steps_per_s: result.log.steps as f64 / elapsed.max(1e-9),
        deterministic: figures(&det_a, nominal(det)),
        robust: figures(&rob_a, nominal(&robust)),
    })
}

/// Prints both plans side by side.
pub fn print(s: &RobustSummary) {
    println!(
        "robust search: {} candidates × {} cars, {:.2e} steps/s; out of sample on {} fresh cars:",
        s.evaluations, s.samples, s.steps_per_s, s.out_of_sample_cars
    );
    println!("  plan            P(count)  (95 % interval)   P50 s    P95 s  nominal s");
    for (name, f) in [("deterministic", &s.deterministic), ("robust", &s.robust)] {
        println!(
            "  {name:<14} {:>7.1} %  ({:.1}–{:.1} %)  {:>7.1}  {:>7.1}  {:>8.1}",
            100.0 * f.p_count,
            100.0 * f.p_count_ci[0],
            100.0 * f.p_count_ci[1],
            f.p50_s,
            f.p95_s,
            f.nominal_time_s
        );
    }
    for w in &s.watch {
        println!("  watch: {w}");
    }
}

/// Cars per candidate in `evlap bench`'s robust lanes.
const BENCH_CARS: usize = 16;

/// `evlap bench`'s robust lanes: `lanes / 16` search-like strategies, each on the same 16
/// sampled cars of the scenario's uncertainty (`None` without one), with their starts.
#[allow(clippy::type_complexity)]
pub fn bench_lanes(
    sc: &Scenario,
    lanes: usize,
    rng: &mut impl rand::Rng,
) -> Option<(
    evlap::sim::batch::StrategyBatch,
    evlap::sim::batch::ParamBatch,
    Vec<evlap::sim::LapStart>,
)> {
    use evlap::opt::sample::{Spread, sample_strategies};
    use evlap::sim::batch::ParamBatch;
    let u = sc.uncertainty.as_ref()?;
    let rows = (lanes / BENCH_CARS).max(1);
    let gears = sc.car.drivetrain.gears();
    let strategies = sample_strategies(gears, sc.track.length_m, rows, 24, 12, Spread::SEARCH, rng)
        .repeated(BENCH_CARS);
    let (_, cars) = sample_cars(u, &sc.car, &sc.race, 1, 0, BENCH_CARS);
    let n = strategies.len();
    let mut params = ParamBatch::default();
    for i in 0..n {
        params.push(&cars[i % BENCH_CARS].params);
    }
    params.plant = (0..n).map(|i| cars[i % BENCH_CARS].plants[0]).collect();
    let starts = (0..n)
        .map(|i| evlap::sim::LapStart {
            soc: cars[i % BENCH_CARS].initial_soc,
            ..sc.start
        })
        .collect();
    Some((strategies, params, starts))
}
