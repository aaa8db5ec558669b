//! `evlap optimise --robust`: a plan that finishes with a stated probability on the car's
//! uncertainty, searched after the deterministic optimum and assessed beside it out of sample.

use std::path::Path;

use serde::{Deserialize, Serialize};

use evlap::io::results::write_atomic;
use evlap::io::strategy_file::strategy_toml;
use evlap::io::{InputError, Scenario};
pub use evlap::opt::assess::OUT_OF_SAMPLE_CARS;
use evlap::opt::assess::{Robust, sample_cars};
use evlap::opt::evaluator::InProcess;
pub use evlap::opt::robust::PlanFigures;
use evlap::opt::robust::robust_search;
use evlap::opt::search::SearchSettings;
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
    let problem = common::race_problem(sc, *rules, space, &bar);
    let robust = Robust {
        cars,
        finish_prob: r.finish_prob,
    };
    let settings = SearchSettings {
        population,
        checkpoint_dir: Some(out.join("checkpoint_robust")),
        ..SearchSettings::evaluations(seed, r.evals)
    };
    let found = robust_search(
        problem,
        robust,
        &u,
        det,
        &settings,
        &InProcess,
        seed,
        OUT_OF_SAMPLE_CARS,
    )?;
    bar.finish();
    let log = &found.result.log;
    write_atomic(
        &out.join("robust_strategy.toml"),
        strategy_toml(
            &found.plan,
            &format!(
                "evlap optimise --robust --finish-prob {} --samples {} --seed {seed} on {}",
                r.finish_prob, r.samples, sc.file.name
            ),
        )
        .as_bytes(),
    )?;
    Ok(RobustSummary {
        p_count: found.robust.p_count,
        watch: found.watch.clone(),
        finish_prob: r.finish_prob,
        samples: r.samples,
        out_of_sample_cars: OUT_OF_SAMPLE_CARS,
        evaluations: log.evaluations,
        steps_per_s: log.steps as f64 / found.search_s.max(1e-9),
        deterministic: found.deterministic,
        robust: found.robust,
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
