//! `evlap race`: the attacks of a race with full traces.

use std::path::PathBuf;

use anyhow::Context;

use evlap::io::Scenario;
use evlap::io::results::{create_dir, default_out_dir};
use evlap::io::strategy_file::load_strategy;
use evlap::report::race::format_target_table;
use evlap::sim::race::run_race;

use super::common;

/// Run the race (every attack on one charge) with a strategy file and write the results.
///
/// Writes summary.json (race and attack times, energy per attack, …), one trace per attack
/// (attack<N>_trace.csv) with its picture, the driver's table targets.csv and copies of the
/// scenario and of the strategy (strategy.toml, for `evlap card`). A strategy
/// written by `evlap optimise` reproduces its summary exactly.
///
/// Exit 1 (after writing the results) if the plan does not count: an attack ends before the
/// line (breaker trip, cut-off, stall, time limit, numerical failure) or a rule is broken (the
/// SOC reserve, the breaker's margin). Exit 2 for a missing or damaged scenario or strategy.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Strategy file (TOML), e.g. best_strategy.toml from `evlap optimise`.
    #[arg(long)]
    strategy: PathBuf,
    /// Run one lap instead of the scenario's race.
    #[arg(long)]
    lap: bool,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    plots: common::PlotArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let rules = if a.lap { sc.lap_rules() } else { sc.race };
    let strategy = load_strategy(
        &a.strategy,
        sc.car.drivetrain.gears(),
        sc.track.length_m,
        rules.attacks,
    )?;
    let (runs, outcome) = run_race(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy.attack_strategies(),
        &rules,
    );
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir("race", &sc.file.name));
    let _lock = evlap::io::run_folder::lock_folder(&out)?;
    create_dir(&out)?;
    let rows = common::write_race_files(&out, &sc, &runs)?;
    common::plot_race(&out, &sc, &runs, a.plots)?;
    // The plan, for `evlap card` (unless it is that very file).
    let copy = out.join("strategy.toml");
    if std::fs::canonicalize(&copy).ok() != std::fs::canonicalize(&a.strategy).ok() {
        std::fs::copy(&a.strategy, &copy).context("copying the strategy")?;
    }
    let objective = if a.lap { "lap" } else { "race" };
    common::json(
        &out,
        "summary.json",
        &common::race_summary(&sc, objective, &outcome),
    )?;
    common::print_race(
        &format!("{} — {}", sc.file.name, a.strategy.display()),
        &outcome,
    );
    println!("\n{}", format_target_table(&rows));
    println!("wrote {}", out.display());
    // A plan that does not count is a failed run (exit 1), as an infeasible `optimise` is; its
    // results are on disk to show why.
    match outcome.violation {
        Some(v) => Err(anyhow::anyhow!(
            "the {objective} does not count: {v} (results in {})",
            out.display()
        )),
        None => Ok(()),
    }
}
