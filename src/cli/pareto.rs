//! `evlap pareto`: race time against the energy budget.

use std::path::PathBuf;

use evlap::io::Scenario;
use evlap::io::results::{CsvText, create_dir, default_out_dir, write_atomic};
use evlap::opt::baseline::Tuned;
use evlap::opt::pipeline::{Optimisation, Start, optimise};
use evlap::opt::search::SearchSettings;
use evlap::report::format::mmss;

use super::common::{self, Bar};
use super::optimise::{Objective, Shifts};

/// Race time against the energy budget.
///
/// For each budget, the searches' best race that stays within it (and within the pack and the
/// other race rules), each search seeded with its budget's lower-bound speed profile.
///
/// Writes pareto.csv (budget, the lower bound, the best race time found, its energy, whether it
/// counts, the gap) into DIR and prints the front. Without --budgets-wh the budgets are 70, 80, 90 and 100 % of the energy the
/// paper-style baseline (constant target, scenario thresholds) uses on the scenario's pack.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Energy budgets, W·h (comma-separated).
    #[arg(long, value_delimiter = ',', value_parser = super::common::f64_in(0.0, true, 1e6))]
    budgets_wh: Vec<f64>,
    /// What to minimise.
    #[arg(long, value_enum, default_value_t = Objective::Race)]
    objective: Objective,
    /// Evaluation budget per energy budget. The default gives kv40's front within 1.3 s for seeds
    /// 1 and 2 (about two minutes in all); at 4000 a point moved by up to 32 s with the seed, and
    /// the front was not always monotone.
    #[arg(long, default_value_t = 12000)]
    evals: u64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Shift thresholds to search, as in `evlap optimise`: a pair per gear (default), one pair
    /// for all gears, or a pair per gear with its own rules on the three steepest climbs.
    #[arg(long, value_enum, default_value_t = Shifts::PerGear)]
    shifts: Shifts,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Pictures: pareto.svg beside pareto.csv.
    #[command(flatten)]
    plots: common::PlotArgs,
}

/// One point of the front.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontPoint {
    /// Energy budget, W·h.
    pub budget_wh: f64,
    /// Best race time found, s (None: no race within the budget counted).
    pub race_time_s: Option<f64>,
    /// Energy that race used, W·h.
    pub energy_wh: Option<f64>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let rules = a.objective.rules(&sc);
    for &b in &a.budgets_wh {
        anyhow::ensure!(
            b.is_finite() && b > 0.0,
            "--budgets-wh: every budget must be > 0, got {b}"
        );
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir("pareto", &sc.file.name));
    let _lock = evlap::io::run_folder::lock_folder(&out)?;
    create_dir(&out)?;
    let settings = SearchSettings::evaluations(a.seed, a.evals);
    // Every budget searches the same space (the budget is a race rule, not a strategy).
    let space = common::default_space(
        &sc,
        rules.attacks,
        common::DEFAULT_TARGET_KNOTS,
        common::DEFAULT_CAP_KNOTS,
        a.shifts.space(&sc.track),
    );
    let budgets = if a.budgets_wh.is_empty() {
        // The unconstrained baseline's energy sets the scale.
        let bar = Bar::new(None, None, None);
        let problem = common::race_problem(&sc, rules, space.clone(), &bar);
        let b = evlap::opt::baseline::tune_constant_target(
            &problem,
            &sc.strategy.shift,
            sc.car.controller.battery_current_limit_a,
        )?;
        bar.finish();
        let e = match b {
            Tuned::Counts(b) => b.outcome.energy_wh(),
            Tuned::Closest(_) => anyhow::bail!(
                "the {} is infeasible for {}: no front to draw",
                a.objective.name(),
                sc.file.name
            ),
        };
        [0.7, 0.8, 0.9, 1.0]
            .iter()
            .map(|f| (f * e * 10.0).round() / 10.0)
            .collect()
    } else {
        a.budgets_wh.clone()
    };
    println!(
        "{} — {} time against energy, {} evaluations per budget",
        sc.file.name,
        a.objective.name(),
        a.evals
    );
    // The bound for every budget, one solver reused (valid for the search space's largest cap).
    let bound_settings = common::race_bound_settings(&sc, &rules, &space);
    let budgets_j: Vec<f64> = budgets.iter().map(|wh| wh * 3600.0).collect();
    let bounds = evlap::opt::bound::BoundProblem::new(&sc.car, &sc.track, &bound_settings)?
        .solve_budgets(&budgets_j)?;
    let mut csv = CsvText::new([
        "budget_wh",
        "bound_s",
        "race_time_s",
        "energy_wh",
        "feasible",
        "gap",
    ])?;
    let mut front = Vec::new();
    for (&budget, b) in budgets.iter().zip(&bounds) {
        let bound_s = b.time_s();
        let mut r = rules;
        r.energy_budget_wh = Some(budget);
        let bar = Bar::new(Some(a.evals), None, None);
        let found = optimise(
            &common::race_problem(&sc, r, space.clone(), &bar),
            &sc.strategy.shift,
            &settings,
            Start {
                search_anyway: true,
                bound: b.solution.as_ref(),
            },
        )?;
        bar.finish();
        let point = match &found {
            Optimisation::Optimised(o) if o.outcome.feasible() => FrontPoint {
                budget_wh: budget,
                race_time_s: Some(o.outcome.total_time_s),
                energy_wh: Some(o.outcome.energy_wh()),
            },
            _ => FrontPoint {
                budget_wh: budget,
                race_time_s: None,
                energy_wh: None,
            },
        };
        let gap = match (bound_s, point.race_time_s) {
            (Some(b), Some(t)) => Some(evlap::report::format::gap(t, b)),
            _ => None,
        };
        let opt = common::csv_field;
        csv.row([
            budget.to_string(),
            opt(bound_s),
            opt(point.race_time_s),
            opt(point.energy_wh),
            point.race_time_s.is_some().to_string(),
            opt(gap),
        ])?;
        println!(
            "  {:>7.1} Wh: bound {:>9}   search {}",
            budget,
            bound_s.map_or(format!("({})", b.status.as_str()), mmss),
            match (point.race_time_s, point.energy_wh) {
                (Some(t), Some(e)) => format!("{} ({t:.1} s) using {e:.2} Wh", mmss(t)),
                _ => "no race within this budget counts".into(),
            }
        );
        front.push(point);
    }
    write_atomic(&out.join("pareto.csv"), csv.finish()?.as_bytes())?;
    if let Some(format) = a.plots.format() {
        let bound_points: Vec<(f64, f64)> = budgets
            .iter()
            .zip(&bounds)
            .filter_map(|(&e, b)| b.time_s().map(|t| (e, t)))
            .collect();
        let search_points: Vec<(f64, f64)> = front
            .iter()
            .filter_map(|p| p.race_time_s.map(|t| (p.budget_wh, t)))
            .collect();
        if !(bound_points.is_empty() && search_points.is_empty()) {
            evlap::plot::compare::plot_pareto(
                &bound_points,
                &search_points,
                &evlap::plot::picture_path(&out.join("pareto.csv"), format),
            )?;
        }
    }
    println!("wrote {}", out.display());
    Ok(())
}
