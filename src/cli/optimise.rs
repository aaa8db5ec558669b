//! `evlap optimise`: search the strategy that minimises the race (or lap) time.

use std::path::PathBuf;
use std::time::Instant;

use evlap::io::results::{create_dir, default_out_dir, write_atomic};
use evlap::io::strategy_file::strategy_toml;
use evlap::io::{InputError, Scenario, run_folder};
use evlap::opt::pipeline::{Optimisation, Optimised, Start, optimise_seeded};
use evlap::opt::search::SearchSettings;
use evlap::plot::convergence::{ConvergencePoint, convergence_csv};
use evlap::report::format::{gap, mmss};
use evlap::sim::race::RaceRules;
use serde::{Deserialize, Serialize};

use super::common::{self, Bar};
use super::optimise_checkpoint::{
    self, BOUND_FILE, BoundRest, best_bound_s, read_bound, write_bound,
};
use super::optimise_report::{Summary, baseline_summary, infeasible};
use super::phases::Phases;

/// Which time to minimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The KV-40 race: the sum of the attacks' times on one charge.
    Race,
    /// One lap.
    Lap,
}

impl Objective {
    /// The objective's name in results.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Race => "race",
            Objective::Lap => "lap",
        }
    }

    /// The race rules this objective applies to a scenario.
    pub fn rules(self, sc: &Scenario) -> RaceRules {
        match self {
            Objective::Race => sc.race,
            Objective::Lap => sc.lap_rules(),
        }
    }
}

/// Search the strategy that minimises the race (or lap) time under the race rules.
///
/// A strategy is the shift thresholds, a target-speed profile and a current-cap profile by
/// distance, and a speed and cap scale per attack.
///
/// The search: the paper's thresholds with a constant target tuned to the rules (the baseline
/// and first seed); an exhaustive grid over global shift thresholds; a particle swarm over the
/// whole strategy, each generation one batch in the batch simulator; a Nelder–Mead polish.
/// Writes into DIR: best_strategy.toml, summary.json, convergence.csv, targets.csv (the driver's
/// table), one trace per attack, and checkpoints (a killed run continues with --resume DIR).
/// Without --time or --evals the run stops after 40000 candidates (about a minute on 2 cores).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML); not needed with --resume.
    #[arg(required_unless_present = "resume", conflicts_with = "resume")]
    scenario: Option<PathBuf>,
    /// What to minimise.
    #[arg(long, value_enum, default_value_t = Objective::Race, conflicts_with = "resume")]
    objective: Objective,
    /// Wall-clock budget of the whole run, e.g. 90s, 10m, 8h: the plain lower bound first (its
    /// solution seeds the search), then the search in the time it leaves, with the bound's
    /// tightening (see --bound-solves) beside it.
    #[arg(long, value_parser = common::parse_duration, conflicts_with = "resume")]
    time: Option<std::time::Duration>,
    /// Evaluation budget (candidate races).
    #[arg(long, conflicts_with = "resume")]
    evals: Option<u64>,
    /// Stop once the best race is within this relative gap of the lower bound (e.g. 0.02).
    #[arg(long, allow_negative_numbers = true, value_parser = common::f64_in(0.0, false, 10.0), conflicts_with = "resume")]
    gap: Option<f64>,
    /// Seed of every random choice: the same seed gives the same result.
    #[arg(long, default_value_t = 1, conflicts_with = "resume")]
    seed: u64,
    /// Particles in the swarm.
    #[arg(long, default_value_t = 48, value_parser = common::whole_in::<4, 100_000>, conflicts_with = "resume")]
    population: usize,
    /// Target-speed knots along the lap (default: 48 for the race, 24 for a lap).
    #[arg(long, value_parser = common::whole_in::<2, 10_000>, conflicts_with = "resume")]
    target_knots: Option<usize>,
    /// Current-cap knots along the lap (0: no cap profile, the controller's limit; default: 24
    /// for the race, 12 for a lap).
    #[arg(long, value_parser = common::whole_in::<0, 10_000>, conflicts_with = "resume")]
    cap_knots: Option<usize>,
    /// Shift thresholds to search: a pair per gear (default; on kv40's race with 24 target and 12
    /// cap knots 1441.2 s against 1455.8 s for one pair), one up/down pair for all gears
    /// (searched on a grid first), or a pair per gear plus, on each of the three steepest 250 m
    /// climbs, its own pair and highest gear (kv40's race at the default budget, seeds 1/2/3:
    /// 1439.2/1438.9/1439.0 s against 1439.6/1440.6/1439.4 s per gear).
    #[arg(long, value_enum, default_value_t = Shifts::PerGear, conflicts_with = "resume")]
    shifts: Shifts,
    /// Solves that tighten the lower bound with the charge fast races must draw, on a 20 m grid
    /// (below 10: the plain bound; from 108 on, a third as many on a 10 m grid, each about three
    /// times the work and tighter). Default: 12, or with --time one per 5 s of it (at most 400;
    /// under 50 s, the plain bound).
    #[arg(long, conflicts_with = "resume")]
    bound_solves: Option<usize>,
    /// Seed the search also with the dynamic programme's strategies (docs/dp.md): the race DP's
    /// (the race's attacks priced on charge and heat with the scenario's shift rules, a price
    /// search of 24 trials on a 5 m × 0.2 m/s grid, about 5 s of CPU each) and one standing
    /// attack solved with the shift rules at 100/90/80 % of its cap, resampled at the search's
    /// knots. Each is also raced as it is, and is the result if it beats the search's best.
    #[arg(long)]
    seed_dp: bool,
    /// Output folder (default: a new folder under results/).
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its last checkpoint with its own settings (run.json):
    /// the scenario and the search's options cannot be given with it; --robust (with its
    /// options) adds a robust search to a finished run.
    #[arg(long)]
    resume: Option<PathBuf>,
    // Pictures (issue 6): trace and convergence plots, --no-plots / --png.
    #[command(flatten)]
    plots: common::PlotArgs,
    /// After the deterministic optimum, search a plan that counts on at least --finish-prob of
    /// the scenario's sampled cars ([uncertainty]): every candidate races the same --samples
    /// cars, its cost the --finish-prob quantile of their race costs. Both plans are assessed on
    /// 2000 fresh cars; writes robust_strategy.toml and summary.json's `robust` table.
    #[arg(long)]
    robust: bool,
    /// Share of the sampled cars on which the robust plan must count.
    #[arg(long, default_value_t = 0.95, requires = "robust")]
    finish_prob: f64,
    /// Sampled cars every candidate of the robust search meets.
    #[arg(long, default_value_t = 32, requires = "robust")]
    samples: usize,
    /// Candidates of the robust search (each raced on --samples cars).
    #[arg(long, default_value_t = 2000, requires = "robust")]
    robust_evals: u64,
}

/// The settings of a run, kept in `run.json` so that `--resume` continues with them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct RunSettings {
    scenario: PathBuf,
    objective: Objective,
    time_s: Option<f64>,
    evals: Option<u64>,
    gap: Option<f64>,
    seed: u64,
    population: usize,
    target_knots: usize,
    cap_knots: usize,
    #[serde(default)]
    bound_solves: usize,
    #[serde(default)]
    shifts: Shifts,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    seed_dp: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    robust: Option<super::robust::RobustSettings>,
}

/// Which shift thresholds a run searches (a `run.json` without the field is from before the
/// choice, when runs searched global thresholds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Shifts {
    /// One up/down pair for every gear.
    #[default]
    Global,
    /// An up/down pair per gear.
    PerGear,
    /// An up/down pair per gear, and on each of the three steepest 250 m climbs its own pair and
    /// highest gear.
    PerGearClimbs,
}

impl Shifts {
    /// The shift space a search of this kind moves on `track`.
    pub fn space(self, track: &evlap::model::track::Track) -> evlap::opt::strategy::ShiftSpace {
        match self {
            Shifts::Global => common::GLOBAL_SHIFT,
            Shifts::PerGear => common::PER_GEAR_SHIFT,
            Shifts::PerGearClimbs => evlap::opt::strategy::per_gear_climbs_shift(track),
        }
    }
}

/// Tightening solves of the bound without --time or --bound-solves.
const DEFAULT_BOUND_SOLVES: usize = 12;

/// The share of a `--time` budget after which the bound's tightening starts no further trial (a
/// loaded machine solves slower than the one-solve-per-5-s rule assumes).
const BOUND_SHARE: f64 = 0.5;

/// Target-speed knots of the race's default search.
const RACE_TARGET_KNOTS: usize = 48;

/// Current-cap knots of the race's default search.
const RACE_CAP_KNOTS: usize = 24;

/// Default evaluation budget without --time or --evals.
const DEFAULT_EVALS: u64 = 40_000;

pub fn run(a: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let (settings, out, robust_added) = match &a.resume {
        Some(dir) => {
            let run_json = dir.join("run.json");
            let text = std::fs::read_to_string(&run_json)
                .map_err(|e| InputError::file(&run_json, format!("not a run folder ({e})")))?;
            let mut s: RunSettings = serde_json::from_str(&text).map_err(|e| {
                InputError::file(&run_json, format!("damaged ({e}): cannot resume"))
            })?;
            // A finished deterministic run gains a robust search with --resume DIR --robust:
            // run.json and the manifest say so once the lock is held and the checkpoints are
            // verified against the settings they were written with. A robust run resumes with
            // its own robust settings; other ones on the command line are refused.
            let asked = a.robust.then_some(super::robust::RobustSettings {
                finish_prob: a.finish_prob,
                samples: a.samples,
                evals: a.robust_evals,
            });
            let add = match (&s.robust, asked) {
                (None, Some(r)) => Some(r),
                (Some(have), Some(r)) if *have != r => {
                    return Err(InputError::file(
                        &run_json,
                        format!(
                            "the run's robust search has other settings (--finish-prob {} --samples {} --robust-evals {}): resume it without --robust",
                            have.finish_prob, have.samples, have.evals
                        ),
                    )
                    .into());
                }
                _ => None,
            };
            s.robust = s.robust.or(add);
            (s, dir.clone(), add.is_some())
        }
        None => {
            let scenario = a.scenario.clone().expect("clap requires it");
            if let Some(g) = a.gap {
                anyhow::ensure!(g >= 0.0, "--gap must be ≥ 0");
            }
            anyhow::ensure!(a.population >= 4, "--population must be at least 4");
            if a.robust {
                anyhow::ensure!(
                    a.finish_prob > 0.0 && a.finish_prob <= 1.0,
                    "--finish-prob must be in (0, 1]"
                );
                anyhow::ensure!(a.samples >= 1, "--samples must be at least 1");
            }
            // The race's richer profiles pay on its default budget (kv40, 40 000 candidates,
            // seeds 1/2/3: 1441.2/1439.2/1441.2 s with 24 and 12 knots, 1436.2/1436.1/1439.4 s
            // with 48 and 24; seed 1 again with the bound's later rows and seeds: 1441.2 against
            // 1439.6 s); the lap's do not (seed 1: 443.0 against 446.6 s).
            let (target_knots, cap_knots) = match a.objective {
                Objective::Race => (RACE_TARGET_KNOTS, RACE_CAP_KNOTS),
                Objective::Lap => (
                    super::common::DEFAULT_TARGET_KNOTS,
                    super::common::DEFAULT_CAP_KNOTS,
                ),
            };
            let target_knots = a.target_knots.unwrap_or(target_knots);
            let cap_knots = a.cap_knots.unwrap_or(cap_knots);
            anyhow::ensure!(target_knots >= 2, "--target-knots must be at least 2");
            let s = RunSettings {
                scenario: std::path::absolute(&scenario).unwrap_or(scenario),
                objective: a.objective,
                time_s: a.time.map(|d| d.as_secs_f64()),
                evals: if a.time.is_none() && a.evals.is_none() {
                    Some(DEFAULT_EVALS)
                } else {
                    a.evals
                },
                gap: a.gap,
                seed: a.seed,
                population: a.population,
                target_knots,
                cap_knots,
                shifts: a.shifts,
                seed_dp: a.seed_dp,
                robust: a.robust.then_some(super::robust::RobustSettings {
                    finish_prob: a.finish_prob,
                    samples: a.samples,
                    evals: a.robust_evals,
                }),
                bound_solves: a.bound_solves.unwrap_or_else(|| {
                    a.time.map_or(DEFAULT_BOUND_SOLVES, |d| {
                        ((d.as_secs_f64() / 5.0) as usize).min(400)
                    })
                }),
            };
            (s, PathBuf::new(), false)
        }
    };
    let sc = Scenario::load(&settings.scenario)?;
    let out = if a.resume.is_some() {
        out
    } else {
        a.out
            .clone()
            .unwrap_or_else(|| default_out_dir("optimise", &sc.file.name))
    };
    // One run per folder: the lock comes before anything is written.
    let _lock = run_folder::lock_folder(&out)?;
    if a.resume.is_none() && out.join("run.json").exists() {
        return Err(InputError::file(
            &out.join("run.json"),
            format!(
                "{} holds a run already: continue it with --resume {0}, or choose another --out",
                out.display()
            ),
        )
        .into());
    }
    create_dir(&out)?;
    if a.resume.is_none() {
        common::json(&out, "run.json", &settings)?;
    }
    optimise_checkpoint::open(&out, &sc, a.resume.is_some(), &settings, robust_added)?;
    let rules = settings.objective.rules(&sc);
    if settings.robust.is_some() && sc.uncertainty.is_none() {
        return Err(evlap::io::InputError::at(
            &sc.path,
            "uncertainty",
            "--robust needs an [uncertainty] table in the scenario",
        )
        .into());
    }
    let space = common::default_space(
        &sc,
        rules.attacks,
        settings.target_knots,
        settings.cap_knots,
        settings.shifts.space(&sc.track),
    );
    // A resumed run reads the bound its first session solved (the same numbers: the solves are
    // deterministic), so it neither pays for them again nor loses them from its time budget.
    let bound_file = out.join("checkpoint").join(BOUND_FILE);
    let cached = if a.resume.is_some() {
        read_bound(&bound_file)
    } else {
        None
    };
    // The first sessions' time before their searches, when this session read the bound back.
    let earlier_bound_s = cached.as_ref().map_or(0.0, |c| c.wall_s);
    let phases = Phases::new(t0);
    // The plain bound comes first: its solution seeds the search. The tightening and the
    // battery-aware bound only raise the reported bound, so they run beside the search (unless
    // --gap needs the best bound to stop it), and the run folder keeps the plain bound at once.
    let (bound, rest) = match cached {
        Some(c) => (c.plain, c.rest),
        None => {
            if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
                eprintln!("computing the lower bound …");
            }
            let plain = phases.time("bound: plain (10 m grid)", || {
                common::race_bound(&sc, &rules, &space)
            })?;
            write_bound(&bound_file, &plain, None, t0.elapsed().as_secs_f64())?;
            (plain, None)
        }
    };
    // With a time budget the tightening starts no trial after half of it, and its solves stop
    // at its end (those of a first session: a resumed one has what the budget left it).
    let at = |share: f64| {
        settings.time_s.map(|s| {
            t0 + std::time::Duration::from_secs_f64((share * s - earlier_bound_s).max(0.0))
        })
    };
    let (until, end) = (at(BOUND_SHARE), at(1.0));
    // The tightening and the battery-aware bound, kept in the run folder with `wall_s`, the
    // time before the search (`None`: now, when they run before it).
    let rest_of_bound = |wall_s: Option<f64>| -> anyhow::Result<BoundRest> {
        let tightened = if bound.time_s().is_some() {
            common::tightened_bound(
                &sc,
                &rules,
                &space,
                settings.bound_solves,
                until,
                end,
                &phases,
            )?
        } else {
            None
        };
        let known = [bound.time_s(), tightened.as_ref().map(|p| p.time_s)]
            .into_iter()
            .flatten()
            .reduce(f64::max);
        let battery_s = phases.time("bound: battery-aware", || {
            common::battery_bound(&sc, &rules, &space, known)
        })?;
        let r = BoundRest {
            tightened,
            battery_s,
        };
        let wall_s = wall_s.unwrap_or_else(|| earlier_bound_s + t0.elapsed().as_secs_f64());
        write_bound(&bound_file, &bound, Some(&r), wall_s)?;
        Ok(r)
    };
    let rest = match rest {
        None if settings.gap.is_some() => Some(rest_of_bound(None)?),
        r => r,
    };
    // The bound the search starts with: all of it, or the plain bound while the rest is solved.
    let search_bound_s = best_bound_s(bound.time_s(), rest.as_ref());
    // What this run spent before its search (a resumed run's time budget counts it).
    let before_search_s = earlier_bound_s + t0.elapsed().as_secs_f64();
    // A time budget is the whole run's, the bound's solves included: this session's time so far
    // (`t0`), and the first session's bound when it was read back.
    let search_budget_s = settings
        .time_s
        .map(|s| (s - earlier_bound_s - t0.elapsed().as_secs_f64()).max(0.0));
    let bar = Bar::new(settings.evals, settings.time_s, search_bound_s).started_at(t0);
    let shift = &sc.strategy.shift;
    let thresholds = format!(
        "{:.0}/{:.0} rpm",
        shift.base.up_rpm[0], shift.base.down_rpm[0]
    );
    let search_settings = SearchSettings {
        population: settings.population,
        max_evaluations: settings.evals,
        // The search has what the bound left of a time budget (its shares of swarm, CMA-ES and
        // polish are of that); a resumed run's earlier sessions count with the search's clock.
        time_budget: search_budget_s.map(std::time::Duration::from_secs_f64),
        gap_tolerance: settings.gap,
        bound_s: search_bound_s,
        checkpoint_dir: Some(out.join("checkpoint")),
        ..SearchSettings::evaluations(settings.seed, 0)
    };
    let dp_seeds = if settings.seed_dp {
        let t = std::time::Instant::now();
        let seeds = evlap::opt::dp::seed::race_dp_seeds(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &rules,
            shift,
            space.largest_cap_a(),
            sc.sim.dt_s,
        )?;
        eprintln!(
            "seeded with the dynamic programme's strategy ({:.1} s)",
            t.elapsed().as_secs_f64()
        );
        seeds
    } else {
        Vec::new()
    };
    let search_start = Instant::now();
    let search = || {
        let found = optimise_seeded(
            &common::race_problem(&sc, rules, space.clone(), &bar),
            shift,
            &search_settings,
            Start {
                search_anyway: false,
                bound: bound.solution.as_ref(),
            },
            &dp_seeds,
            &evlap::opt::evaluator::InProcess,
        );
        (found, Instant::now())
    };
    let ((found, search_end), rest) = match rest {
        Some(r) => (search(), r),
        None => std::thread::scope(|scope| -> anyhow::Result<_> {
            let solving = scope.spawn(|| rest_of_bound(Some(before_search_s)));
            let (found, end) = search();
            let rest = solving.join().expect("the bound's thread panicked")?;
            if end.elapsed().as_secs_f64() > 0.05 {
                phases.since("waiting for the bound after the search", end);
            }
            Ok(((found, end), rest))
        })?,
    };
    let found = found?;
    let plain_s = bound.time_s();
    let bound_s = best_bound_s(plain_s, Some(&rest));
    let BoundRest {
        tightened,
        battery_s,
    } = rest;
    bar.finish();
    let Optimised {
        strategy,
        runs,
        outcome,
        log,
        baseline,
        swarm_stop,
        incumbent_seed,
    } = match found {
        Optimisation::Optimised(o) => *o,
        Optimisation::NoBaseline(closest) => {
            return Err(infeasible(
                &sc,
                settings.objective,
                &rules,
                &closest,
                &bound,
            ));
        }
    };
    phases.search(&log, search_start);
    // From the search's last batch to its end: the scalar re-run of the best.
    let last_row = search_start
        + std::time::Duration::from_secs_f64(
            log.convergence
                .last()
                .map_or(0.0, |r| r.elapsed_s - log.elapsed_before_s)
                .max(0.0),
        );
    phases.push(
        "search: scalar re-run of the best",
        phases.at(last_row),
        search_end.saturating_duration_since(last_row).as_secs_f64(),
    );
    let outputs_start = Instant::now();
    let note = format!(
        "evlap optimise --objective {} --seed {} on {}: {} ({})",
        settings.objective.name(),
        settings.seed,
        sc.file.name,
        mmss(outcome.total_time_s),
        if outcome.feasible() {
            "counts"
        } else {
            "does not count"
        }
    );
    write_atomic(
        &out.join("best_strategy.toml"),
        strategy_toml(&strategy, &note).as_bytes(),
    )?;
    let rows = common::write_race_files(&out, &sc, &runs)?;
    let robust = match &settings.robust {
        None => None,
        Some(r) => Some(super::robust::run(
            &sc,
            &rules,
            common::default_space(
                &sc,
                rules.attacks,
                settings.target_knots,
                settings.cap_knots,
                settings.shifts.space(&sc.track),
            ),
            &strategy,
            r,
            settings.seed,
            settings.population,
            &out,
        )?),
    };
    let points: Vec<ConvergencePoint> = log
        .convergence
        .iter()
        .map(|r| ConvergencePoint {
            evaluations: r.evaluations,
            best_cost_s: r.best_cost_s,
            best_feasible: r.best_feasible,
            bound_s,
            phase: r.phase.clone(),
            elapsed_s: Some(r.elapsed_s),
        })
        .collect();
    write_atomic(
        &out.join("convergence.csv"),
        convergence_csv(&points)?.as_bytes(),
    )?;
    let summary = Summary {
        race: common::race_summary(&sc, settings.objective.name(), &outcome),
        bound_s,
        gap: bound_s.map(|b| gap(outcome.total_time_s, b)),
        bound_plain_s: plain_s,
        bound_tightened_s: tightened.as_ref().map(|p| p.time_s),
        bound_battery_s: battery_s,
        bound_tightened_grid_m: tightened.as_ref().map(|p| p.grid_step_m),
        bound_tightened_solves: tightened.as_ref().map_or(0, |p| p.solves),
        evaluations: log.evaluations,
        simulated_steps: log.steps,
        seed: settings.seed,
        baseline: baseline_summary(&baseline, &thresholds),
        improvement_over_baseline_s: outcome
            .feasible()
            .then_some(baseline.outcome.total_time_s - outcome.total_time_s),
        swarm_stop: swarm_stop.clone(),
        wall_time_s: 0.0,
        phase_s: Vec::new(),
        robust,
    };
    // Pictures (issue 6): one per attack trace, and the convergence.
    common::plot_race(&out, &sc, &runs, a.plots)?;
    common::plot_convergence(&out, &sc, settings.objective.name(), a.plots)?;
    phases.since(
        "outputs (files, plots, the robust search if any)",
        outputs_start,
    );
    let summary = Summary {
        wall_time_s: log.elapsed_before_s + t0.elapsed().as_secs_f64(),
        phase_s: phases.list(),
        ..summary
    };
    common::json(&out, "summary.json", &summary)?;
    eprint!("{}", phases.table());

    super::optimise_report::print(
        &summary,
        &thresholds,
        &baseline,
        &outcome,
        incumbent_seed,
        t0.elapsed().as_secs_f64(),
        &rows,
        &out,
    );
    Ok(())
}
