//! What `evlap optimise` reports: its `summary.json`, the run printed on stdout, and the message
//! of a race no constant target makes count.

use std::path::Path;

use evlap::io::Scenario;
use evlap::opt::baseline::Baseline;
use evlap::report::format::{gap, mmss};
use evlap::report::race::{RaceFigures, TargetRow, format_target_table};
use evlap::sim::race::{RaceOutcome, RaceRules};
use serde::Serialize;

use super::common;
use super::optimise::Objective;

#[derive(Debug, Serialize)]
pub(super) struct Summary<'a> {
    #[serde(flatten)]
    pub race: common::RaceSummary<'a>,
    pub bound_s: Option<f64>,
    pub gap: Option<f64>,
    /// The plain bound (10 m grid), s.
    pub bound_plain_s: Option<f64>,
    /// The tightened bound, s, its grid, m, and its solves.
    pub bound_tightened_s: Option<f64>,
    pub bound_tightened_grid_m: Option<f64>,
    pub bound_tightened_solves: usize,
    /// The battery-aware bound (`evlap::opt::dp::bound`), s.
    pub bound_battery_s: Option<f64>,
    pub evaluations: u64,
    pub simulated_steps: u64,
    pub seed: u64,
    pub baseline: BaselineSummary,
    pub improvement_over_baseline_s: Option<f64>,
    pub swarm_stop: String,
    pub wall_time_s: f64,
    /// This session's phases: start and wall time, s (docs/pipeline.md; the bound's tightening
    /// runs beside the search).
    pub phase_s: Vec<super::phases::Phase>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<super::robust::RobustSummary>,
}

#[derive(Debug, Serialize)]
pub(super) struct BaselineSummary {
    description: String,
    target_speed_kmh: f64,
    #[serde(flatten)]
    figures: RaceFigures,
}

pub(super) fn baseline_summary(b: &Baseline, thresholds: &str) -> BaselineSummary {
    BaselineSummary {
        description: format!(
            "scenario's shift thresholds ({thresholds}), constant target tuned to the rules"
        ),
        target_speed_kmh: b.target_mps * 3.6,
        figures: RaceFigures::of(&b.outcome),
    }
}

/// What a finished run prints: the baseline's and the optimised race, the bound and its gap,
/// the search's work (`elapsed_s`: this session's wall time), the driver's target table `rows`,
/// the robust table if any, and the folder `out`.
#[allow(clippy::too_many_arguments)]
pub(super) fn print(
    summary: &Summary,
    thresholds: &str,
    baseline: &Baseline,
    outcome: &RaceOutcome,
    incumbent_seed: Option<usize>,
    elapsed_s: f64,
    rows: &[TargetRow],
    out: &Path,
) {
    println!(
        "{} — {} objective, seed {}",
        summary.race.scenario, summary.race.objective, summary.seed
    );
    common::print_race(
        &format!(
            "baseline: {thresholds}, constant {:.1} km/h",
            baseline.target_mps * 3.6
        ),
        &baseline.outcome,
    );
    common::print_race("optimised:", outcome);
    if let Some(i) = incumbent_seed {
        println!(
            "  (the dynamic programme's seed {} raced as it is: faster than the search's best)",
            i + 1
        );
    }
    if let Some(b) = summary.bound_s {
        println!(
            "  lower bound {} ({b:.1} s): gap {:.2} %",
            mmss(b),
            100.0 * gap(outcome.total_time_s, b)
        );
        if let (Some(plain), Some(t), Some(grid_m)) = (
            summary.bound_plain_s,
            summary.bound_tightened_s,
            summary.bound_tightened_grid_m,
        ) {
            println!(
                "    plain bound {plain:.1} s; tightened by the charge of fast races {t:.1} s ({} solves, {grid_m:.0} m grid)",
                summary.bound_tightened_solves
            );
        }
    }
    println!(
        "  {} candidates ({} steps) in {:.1} s; swarm: {}",
        summary.evaluations, summary.simulated_steps, elapsed_s, summary.swarm_stop
    );
    println!(
        "\ndriver's target table (targets.csv):\n{}",
        format_target_table(rows)
    );
    if let Some(r) = &summary.robust {
        super::robust::print(r);
    }
    println!("wrote {}", out.display());
}

/// The error of a race (or lap) that no constant target makes count: why the closest fails,
/// what energy the attacks would need, and whether the bound's relaxation is infeasible too.
pub(super) fn infeasible(
    sc: &Scenario,
    objective: Objective,
    rules: &RaceRules,
    closest: &Baseline,
    bound: &evlap::opt::bound::BoundResult,
) -> anyhow::Error {
    let o = &closest.outcome;
    let drawn = o.energy_wh();
    let covered_m: f64 = o.attacks.iter().map(|a| a.distance_m).sum();
    let mut msg = format!(
        "the {} is infeasible for {}: no constant target makes it count, and the closest ({:.1} km/h) fails because {}",
        objective.name(),
        sc.file.name,
        closest.target_mps * 3.6,
        o.violation.map_or("—".into(), |v| v.to_string())
    );
    if covered_m > 0.0 {
        let per_lap = drawn * sc.track.length_m / covered_m;
        let need = per_lap * rules.attacks as f64;
        msg.push_str(&format!(
            "; at that pace a lap takes ≈ {per_lap:.1} Wh and the pack gave {drawn:.1} Wh over {covered_m:.0} m before it stopped, so {} attack(s) need ≈ {need:.0} Wh, ≈ {:.0} Wh more than this pack delivers",
            rules.attacks,
            need - drawn
        ));
    }
    if bound.status == evlap::opt::bound::BoundStatus::Infeasible {
        msg.push_str(
            "; the lower bound's relaxation is infeasible too, so no strategy can make it count",
        );
    }
    if objective == Objective::Race {
        msg.push_str(" — optimise a single lap with --objective lap");
    }
    anyhow::anyhow!(msg)
}
