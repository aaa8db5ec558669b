//! Pieces the subcommands share: the default search space and the bound's settings for a
//! scenario; the progress bar ([`super::progress`]) and the race outputs ([`super::output`]),
//! re-exported.

use evlap::io::Scenario;
use evlap::io::ranges::short;
use evlap::opt::objective::Progress;
use evlap::opt::strategy::{ShiftSpace, StrategySpace};

pub use super::output::{
    PlotArgs, RaceSummary, csv_field, json, lap_title, plot_convergence, plot_lap, plot_race,
    print_race, race_summary, write_race_files,
};
pub use super::progress::{Bar, parse_duration};

/// A clap value parser for a finite number in `[lo, hi]` (`lo_open`: in `(lo, hi]`): a value
/// outside is a usage error (exit 2) that states the range.
pub fn f64_in(
    lo: f64,
    lo_open: bool,
    hi: f64,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("{s:?} is not a number"))?;
        let above = if lo_open { v > lo } else { v >= lo };
        if v.is_finite() && above && v <= hi {
            Ok(v)
        } else {
            let open = if lo_open { "(" } else { "[" };
            Err(format!(
                "must be a number in {open}{}, {}], got {}",
                short(lo),
                short(hi),
                short(v)
            ))
        }
    }
}

/// A clap value parser for a whole number in `[LO, HI]` (the upper end bounds what is
/// allocated from it).
pub fn whole_in<const LO: usize, const HI: usize>(s: &str) -> Result<usize, String> {
    let v: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a whole number"))?;
    if (LO..=HI).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [{LO}, {HI}], got {v}"))
    }
}

/// Target-speed knots of a lap's default search, and of `compare-gears` and `pareto` (the race
/// in `evlap optimise` searches more).
pub const DEFAULT_TARGET_KNOTS: usize = 24;

/// Current-cap knots of a lap's default search, and of `compare-gears` and `pareto`.
pub const DEFAULT_CAP_KNOTS: usize = 12;

/// The default decision space for a scenario ([`evlap::opt::strategy::default_space`] for its
/// car and lap).
pub fn default_space(
    sc: &Scenario,
    attacks: usize,
    target_knots: usize,
    cap_knots: usize,
    shift: ShiftSpace,
) -> StrategySpace {
    evlap::opt::strategy::default_space(
        &sc.car,
        sc.track.length_m,
        attacks,
        target_knots,
        cap_knots,
        shift,
    )
}

pub use evlap::opt::strategy::{
    CLIMB_WINDOW_M, CLIMBS, GLOBAL_SHIFT, PER_GEAR_SHIFT, SHIFT_DOWN_RATIO, SHIFT_UP_RPM,
};

/// The race of a scenario under `rules` as an optimisation problem over `space`, with a fresh
/// log.
pub fn race_problem<'a>(
    sc: &'a Scenario,
    rules: evlap::sim::race::RaceRules,
    space: StrategySpace,
    progress: &'a dyn Progress,
) -> evlap::opt::objective::RaceProblem<'a> {
    evlap::opt::objective::RaceProblem::new(&sc.car, &sc.track, sc.kernel(), rules, space, progress)
}

/// The lower bound for `rules`, valid for every strategy of `space` (its largest cap and fastest
/// flying start).
pub fn race_bound(
    sc: &Scenario,
    rules: &evlap::sim::race::RaceRules,
    space: &StrategySpace,
) -> anyhow::Result<evlap::opt::bound::BoundResult> {
    let mut settings = race_bound_settings(sc, rules, space);
    if rules.attacks > 1 {
        settings.grid_step_m = RACE_GRID_M;
    }
    Ok(evlap::opt::bound::bound(&sc.car, &sc.track, &settings)?)
}

/// Grid of the plain race bound, m: on kv40's race at 9.2 A it is 0.4 % looser than the 5 m
/// grid (1274.5 s against 1279.3 s) and solves in a third of the time (4.7 s against 14.0 s,
/// measured 2026-12-14). A single lap keeps the 5 m grid.
pub const RACE_GRID_M: f64 = 10.0;

/// The bound for `rules` tightened by the charge floors of fast races
/// ([`evlap::opt::bound::tighten`]) on a 20 m grid, after at most `solves` solves, with no
/// trial started after `until` and every solve stopped by `stop_by`; valid for every strategy of
/// `space`. `None` when the program does not solve or no trial fits.
pub fn tightened_bound(
    sc: &Scenario,
    rules: &evlap::sim::race::RaceRules,
    space: &StrategySpace,
    solves: usize,
    until: Option<std::time::Instant>,
    stop_by: Option<std::time::Instant>,
    phases: &super::phases::Phases,
) -> anyhow::Result<Option<evlap::opt::bound::tighten::TightenedBound>> {
    use evlap::opt::bound::tighten::{TightenSettings, tightened_bound};
    let mut settings = race_bound_settings(sc, rules, space);
    let (grid_m, solves) = tighten_grid(solves);
    settings.grid_step_m = grid_m;
    // Unrefined first: a third less work, the same tolerances (docs/pipeline.md).
    settings.kkt_refinement = false;
    let root = evlap::opt::bound::BoundProblem::new(&sc.car, &sc.track, &settings)?;
    let ts = TightenSettings {
        until,
        stop_by,
        ..TightenSettings::within(solves, root.checkpoints().len())
    };
    if ts.trials == 0 {
        return Ok(None);
    }
    // One phase per trial (the first is the untightened solve), from the progress reports.
    let last = std::sync::Mutex::new((std::time::Instant::now(), 0usize));
    let report = |_: f64, n: usize| {
        let mut l = last.lock().expect("trial lock");
        phases.since(
            format!(
                "bound: tightening, solves {}–{n} ({grid_m:.0} m grid)",
                l.1 + 1
            ),
            l.0,
        );
        *l = (std::time::Instant::now(), n);
    };
    // The battery-aware floors of fast races go into the box first (docs/dp_bound.md); a car
    // that cannot count has none, and the tightening runs on its own.
    use evlap::opt::dp::bound::{BatteryBoundSettings, floored_bound};
    match floored_bound(
        &sc.car,
        &sc.track,
        &root,
        &ts,
        &BatteryBoundSettings::default(),
        &report,
    ) {
        Err(evlap::opt::bound::BoundError::Car(_)) => {
            Ok(tightened_bound(&sc.car, &sc.track, &root, &ts, &report)?)
        }
        r => Ok(r?),
    }
}

/// The battery-aware bound (`evlap::opt::dp::bound`) for `rules`, valid for every strategy of
/// `space`, s (`None` if the car cannot finish). Given the bound `known_s` already found, it
/// stops after one trial if it cannot beat it (then it is below `known_s`).
pub fn battery_bound(
    sc: &Scenario,
    rules: &evlap::sim::race::RaceRules,
    space: &StrategySpace,
    known_s: Option<f64>,
) -> anyhow::Result<Option<f64>> {
    use evlap::opt::dp::bound::{BatteryBoundSettings, battery_bound};
    let settings = race_bound_settings(sc, rules, space);
    let bs = BatteryBoundSettings {
        known_bound_s: known_s.unwrap_or(0.0),
        ..BatteryBoundSettings::default()
    };
    match battery_bound(&sc.car, &sc.track, &settings, &bs) {
        Ok(b) => Ok(Some(b.time_s)),
        Err(evlap::opt::bound::BoundError::Car(_)) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// The bound's settings for `rules`, valid for every strategy of `space`.
pub fn race_bound_settings(
    sc: &Scenario,
    rules: &evlap::sim::race::RaceRules,
    space: &StrategySpace,
) -> evlap::opt::bound::BoundSettings {
    evlap::opt::bound::BoundSettings::for_race(
        &sc.car,
        &sc.sim,
        rules,
        space.largest_cap_a(),
        space.fastest_target_mps(),
    )
}

/// The bound's defaults for a lap of the scenario: its initial SOC and breaker state, its
/// simulator step and lap time limit, and its start (a flying start at the scenario's flying
/// speed, else at its own target at the line).
pub fn lap_bound_settings(sc: &Scenario) -> evlap::opt::bound::BoundSettings {
    let flying = sc.file.sim.start == evlap::io::scenario::StartKind::Flying;
    evlap::opt::bound::BoundSettings::for_lap(&sc.car, &sc.sim, &sc.start, flying)
}

/// Grid of the tightened bound, m: a race solve takes 2–3 s (a sixth of the 5 m grid's) and the
/// plain bound is 0.6 % looser than on the 5 m grid (kv40, 9.2 A: 1271.8 s against 1279.3 s,
/// measured 2026-12-14).
pub const TIGHTEN_GRID_M: f64 = 20.0;

/// The finer grid of a long tightening, m: a solve costs about three on [`TIGHTEN_GRID_M`]
/// and the bound is tighter (kv40 race under the rules, 36 solves: 1340.6 s in 185 s against
/// 1330.6 s in 67 s, measured 2026-12-14).
pub const FINE_TIGHTEN_GRID_M: f64 = 10.0;

/// Budgets of at least this many [`TIGHTEN_GRID_M`] solves are spent on
/// [`FINE_TIGHTEN_GRID_M`], at a third of the count.
pub const FINE_TIGHTEN_MIN_SOLVES: usize = 108;

/// The grid, m, and the number of solves on it for a tightening budget of `solves` solves on
/// [`TIGHTEN_GRID_M`].
fn tighten_grid(solves: usize) -> (f64, usize) {
    if solves >= FINE_TIGHTEN_MIN_SOLVES {
        (FINE_TIGHTEN_GRID_M, solves / 3)
    } else {
        (TIGHTEN_GRID_M, solves)
    }
}
