//! `evlap compare-gears`: gear strategies side by side, each with its speed and current profiles
//! re-optimised to the same race rules and energy.

use std::path::PathBuf;

use evlap::io::Scenario;
use evlap::io::results::{CsvText, create_dir, default_out_dir, write_atomic};
use evlap::io::strategy_file::strategy_toml;
use evlap::opt::pipeline::{Optimisation, Start, optimise};
use evlap::opt::search::SearchSettings;
use evlap::opt::strategy::ShiftSpace;
use evlap::report::format::mmss;

use super::common::{self, Bar};
use super::optimise::Objective;

/// Compare gear strategies, each with its speed and current profiles re-optimised.
///
/// The strategies: the scenario's (paper) thresholds, the best global thresholds, per-gear
/// thresholds, the same with gear jumps (a shift may move several gears with one pause, as a
/// multi-release shifter allows: docs/dp.md), per-section thresholds, and holding a low gear on
/// the steepest climbs.
///
/// Each strategy gets its target-speed and current-cap profiles re-optimised under the same race
/// rules (the same pack, so the same energy budget) with the same search budget and seed, each
/// search seeded with the lower bound's speed profile. A row still moves by a few seconds with
/// --seed: rows closer than that are not ranked (gears.svg colours no row fastest unless it is
/// ahead of every other by more than the seed spread measured at this budget: 3 s from 12000
/// evaluations, 16 s below, measured at 4000; smaller budgets spread more).
/// Writes gears.csv and one strategy file per row into DIR, and prints the table, with each
/// row's gap to the lower bound that holds any gear strategy.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// What to minimise.
    #[arg(long, value_enum, default_value_t = Objective::Race)]
    objective: Objective,
    /// Evaluation budget per strategy. The default ranks kv40's rows the same for seeds 1, 2 and 3
    /// (each row within 3 s across them, about a minute in all); at 4000 a row moved by up to
    /// 16 s with the seed.
    #[arg(long, default_value_t = 12000)]
    evals: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Climbs treated as sections: how many (the steepest 250 m stretches).
    #[arg(long, default_value_t = common::CLIMBS)]
    climbs: usize,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Pictures: gears.svg beside gears.csv.
    #[command(flatten)]
    plots: common::PlotArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let rules = a.objective.rules(&sc);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir("compare-gears", &sc.file.name));
    let _lock = evlap::io::run_folder::lock_folder(&out)?;
    create_dir(&out)?;
    let climbs = sc.track.steepest_climbs(common::CLIMB_WINDOW_M, a.climbs);
    let paper = sc.strategy.shift.clone();
    let (up, ratio) = (common::SHIFT_UP_RPM, common::SHIFT_DOWN_RATIO);
    // Per row: the code name (files and CSV), the description, the picture's name, the space.
    let cases: Vec<(&str, String, String, ShiftSpace, bool)> = vec![
        (
            "paper",
            format!(
                "scenario thresholds {:.0}/{:.0} rpm",
                paper.base.up_rpm[0], paper.base.down_rpm[0]
            ),
            format!(
                "scenario thresholds {:.0}/{:.0} rpm",
                paper.base.up_rpm[0], paper.base.down_rpm[0]
            ),
            ShiftSpace::Fixed(paper.clone()),
            false,
        ),
        (
            "global",
            "best global thresholds".into(),
            "best thresholds, one pair for all gears".into(),
            common::GLOBAL_SHIFT,
            false,
        ),
        (
            "per_gear",
            "thresholds per gear".into(),
            "best thresholds for each gear".into(),
            common::PER_GEAR_SHIFT,
            false,
        ),
        (
            "per_gear_jumps",
            "thresholds per gear, a shift may jump several gears".into(),
            "thresholds per gear with gear jumps".into(),
            common::PER_GEAR_SHIFT,
            true,
        ),
        (
            "per_section",
            "global + own thresholds and highest gear on each climb".into(),
            "own thresholds and top gear on each climb".into(),
            ShiftSpace::Sections {
                up_rpm: up,
                down_ratio: ratio,
                sections: climbs.clone(),
                per_gear: false,
            },
            false,
        ),
        (
            "hold_low_gear",
            "scenario thresholds, a low gear held on each climb".into(),
            "a low gear held on each climb".into(),
            ShiftSpace::HoldLowGear {
                base: paper.clone(),
                sections: climbs.clone(),
            },
            false,
        ),
    ];
    println!(
        "{} — {} objective, {} evaluations per strategy, climbs at {}",
        sc.file.name,
        a.objective.name(),
        a.evals,
        climbs
            .iter()
            .map(|(s, e)| format!("{s:.0}–{e:.0} m"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // One lower bound holds every row: it relaxes the gears altogether, and the rows' spaces share
    // the cap and speed ranges that make it valid (the largest cap, the fastest target).
    let bound_space = common::default_space(
        &sc,
        rules.attacks,
        common::DEFAULT_TARGET_KNOTS,
        common::DEFAULT_CAP_KNOTS,
        common::GLOBAL_SHIFT,
    );
    let bound = common::race_bound(&sc, &rules, &bound_space)?;
    let bound_s = bound.time_s();
    match bound_s {
        Some(b) => println!(
            "  lower bound for any gear strategy: {} ({b:.1} s, plain bound on a 10 m grid)",
            mmss(b)
        ),
        None => println!("  lower bound: the bound's program did not solve"),
    }
    let gap = |t: f64| bound_s.map(|b| evlap::report::format::gap(t, b));
    let mut csv = CsvText::new([
        "strategy",
        "description",
        "feasible",
        "race_time_s",
        "energy_wh",
        "shifts",
        "attack_times_s",
        "evaluations",
        "bound_s",
        "gap",
    ])?;
    let mut table = Vec::new();
    // The car whose shifts may jump every gear at once, for the rows that ask for it.
    let mut jumping = sc.clone();
    jumping.car.shift_timing.max_gears_per_shift = jumping.car.gears.rpm_per_mps.len();
    for (name, description, label, shift_space, jumps) in cases {
        let sc = if jumps { &jumping } else { &sc };
        let space = common::default_space(
            sc,
            rules.attacks,
            common::DEFAULT_TARGET_KNOTS,
            common::DEFAULT_CAP_KNOTS,
            shift_space,
        );
        let bar = Bar::new(Some(a.evals), None, None);
        let settings = SearchSettings::evaluations(a.seed, a.evals);
        let found = optimise(
            &common::race_problem(sc, rules, space, &bar),
            &paper,
            &settings,
            Start {
                search_anyway: false,
                bound: bound.solution.as_ref(),
            },
        )?;
        bar.finish();
        let o = match found {
            Optimisation::Optimised(o) => o,
            Optimisation::NoBaseline(closest) => anyhow::bail!(
                "the {} is infeasible for {} at any constant target ({}); compare gears on --objective lap",
                a.objective.name(),
                sc.file.name,
                closest
                    .outcome
                    .violation
                    .map_or("—".into(), |v| v.to_string())
            ),
        };
        let shifts: u32 = o.outcome.attacks.iter().map(|x| x.shifts).sum();
        let times: Vec<String> = o
            .outcome
            .attacks
            .iter()
            .map(|x| format!("{:.2}", x.lap_time_s))
            .collect();
        csv.row([
            name.to_string(),
            description.to_string(),
            o.outcome.feasible().to_string(),
            o.outcome.total_time_s.to_string(),
            o.outcome.energy_wh().to_string(),
            shifts.to_string(),
            times.join(";"),
            o.log.evaluations.to_string(),
            common::csv_field(bound_s),
            common::csv_field(gap(o.outcome.total_time_s)),
        ])?;
        write_atomic(
            &out.join(format!("{name}_strategy.toml")),
            strategy_toml(&o.strategy, &format!("evlap compare-gears: {description}")).as_bytes(),
        )?;
        println!(
            "  {name:<14} {:>9}  {:6.2} Wh  {:>4} shifts  {}",
            mmss(o.outcome.total_time_s),
            o.outcome.energy_wh(),
            shifts,
            if o.outcome.feasible() {
                "counts"
            } else {
                "does not count"
            }
        );
        table.push((name, description, label, o));
    }
    write_atomic(&out.join("gears.csv"), csv.finish()?.as_bytes())?;
    if let Some(format) = a.plots.format() {
        let rows: Vec<evlap::plot::compare::GearRow> = table
            .iter()
            .filter(|(_, _, _, o)| o.outcome.feasible())
            .map(|(_, _, label, o)| evlap::plot::compare::GearRow {
                name: label.clone(),
                race_time_s: o.outcome.total_time_s,
                energy_wh: o.outcome.energy_wh(),
                shifts: o.outcome.attacks.iter().map(|x| x.shifts).sum(),
                spread_s: seed_spread_s(a.evals),
            })
            .collect();
        if !rows.is_empty() {
            evlap::plot::compare::plot_gear_comparison(
                &rows,
                bound_s,
                &evlap::plot::picture_path(&out.join("gears.csv"), format),
            )?;
        }
    }
    println!(
        "\n{:<14} {:<55} {:>10} {:>9} {:>7} {:>7}",
        "strategy", "", "race", "energy", "shifts", "gap"
    );
    for (name, description, _, o) in &table {
        println!(
            "{:<14} {:<55} {:>10} {:>7.2}Wh {:>7} {:>7}",
            name,
            description,
            mmss(o.outcome.total_time_s),
            o.outcome.energy_wh(),
            o.outcome.attacks.iter().map(|x| x.shifts).sum::<u32>(),
            gap(o.outcome.total_time_s).map_or("—".into(), |g| format!("{:.2} %", 100.0 * g))
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// How far a row's race time moves with the seed at `evals` evaluations per strategy, s: the
/// spreads measured on kv40-race over seeds 1–3 (3 s at 12000, 16 s at 4000; a smaller budget
/// spreads at least as much as 4000).
fn seed_spread_s(evals: u64) -> f64 {
    if evals >= 12000 { 3.0 } else { 16.0 }
}
