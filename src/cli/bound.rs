//! `evlap bound`: the convex lower bound on lap or race time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use evlap::io::results::CsvText;
use evlap::io::{InputError, Scenario, results};
use evlap::opt::bound::{BoundProblem, BoundResult, BoundSettings};
use serde::Serialize;

/// Compute the convex lower bound on the time of one lap or of the race (clarabel).
///
/// No strategy the simulator can drive with the scenario's car (battery current within the cap,
/// breaker never tripped, SOC above the reserve) is faster. Prints the bound, the solve time and
/// whether the energy budget binds; writes bound.json and bound_profile.csv only with --out.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/kv40-race.toml.
    scenario: PathBuf,
    /// Attacks: 1 (a lap) or 3 (the race). Default 1, or the scenario's race with --rules.
    #[arg(long)]
    attacks: Option<usize>,
    /// Grid step, m.
    #[arg(long, default_value_t = 5.0)]
    grid_m: f64,
    /// Terminal energy budget over all attacks, W·h (default: the energy between the initial
    /// and the reserve SOC).
    #[arg(long)]
    budget_wh: Option<f64>,
    /// SOC the race must end above (default 0, or the race rules' reserve with --rules).
    #[arg(long, alias = "reserve-soc")]
    soc_reserve: Option<f64>,
    /// Battery-current cap, A (default: the controller's battery-current limit, or with --rules
    /// the largest cap `evlap optimise` searches). Must be at least the largest cap of any
    /// strategy the bound is compared with.
    #[arg(long)]
    cap_a: Option<f64>,
    /// The bound `evlap optimise` reports as its plain bound (on --grid-m 10): the scenario's
    /// race rules (`[race]`: attacks, start, rest between attacks, reserve SOC, breaker heat
    /// margin) and the largest battery-current cap of optimise's default search. Without it the
    /// bound assumes every attack starts with a cold breaker and allows heat up to the trip.
    #[arg(long)]
    rules: bool,
    /// Ignore the track's cornering envelope.
    #[arg(long)]
    no_cornering: bool,
    /// Also partition the races on the charge they draw, with at most this many solves on the
    /// same grid, and print the tightened bound (0: none). See `evlap::opt::bound::partition`.
    #[arg(long, default_value_t = 0)]
    partition_solves: usize,
    /// Also tighten the bound by the charge that fast races must draw, with at most this many
    /// solves on the same grid, and print it (0: none). See
    /// `evlap::opt::bound::tighten`.
    #[arg(long, default_value_t = 0)]
    tighten_solves: usize,
    /// Also tighten the convex bound by the battery-aware bound's charge floors of fast races
    /// (cheap: no charge solves), with this many bisection trials of one solve each on the same
    /// grid, and print it (0: none). The tightening (--tighten-solves) runs its charge solves
    /// inside these floors unless --no-battery-bound. See `evlap::opt::dp::bound::floored_bound`.
    #[arg(long, default_value_t = 0)]
    floor_trials: usize,
    /// Skip the battery-aware bound (`evlap::opt::dp::bound`) and its floors; the reported bound
    /// is then the convex one alone (or tightened by its own charge solves).
    #[arg(long)]
    no_battery_bound: bool,
    /// Print the result as JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write bound.json and bound_profile.csv into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// What `bound.json` holds.
#[derive(Debug, Serialize)]
struct BoundReport<'a> {
    scenario: &'a str,
    settings: &'a BoundSettings,
    relaxed_car: &'a evlap::opt::bound::RelaxedCar,
    result: &'a BoundResult,
    #[serde(skip_serializing_if = "Option::is_none")]
    partition: Option<&'a evlap::opt::bound::partition::PartitionBound>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tightened: Option<&'a evlap::opt::bound::tighten::TightenedBound>,
    /// The convex bound with the battery-aware floors alone (`--floor-trials`).
    #[serde(skip_serializing_if = "Option::is_none")]
    floored: Option<&'a evlap::opt::bound::tighten::TightenedBound>,
    #[serde(skip_serializing_if = "Option::is_none")]
    battery: Option<&'a evlap::opt::dp::bound::BatteryBound>,
    /// The best of the bounds computed, s.
    reported_bound_s: Option<f64>,
}

fn bad(flag: &str, msg: String) -> anyhow::Error {
    InputError::at(Path::new("command line"), flag, msg).into()
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let attacks = a
        .attacks
        .unwrap_or(if a.rules { sc.race.attacks } else { 1 });
    if attacks != 1 && attacks != 3 {
        return Err(bad("--attacks", format!("must be 1 or 3, got {attacks}")));
    }
    let mut s = if a.rules {
        let rules = evlap::sim::race::RaceRules { attacks, ..sc.race };
        let space = super::common::default_space(
            &sc,
            rules.attacks,
            super::common::DEFAULT_TARGET_KNOTS,
            super::common::DEFAULT_CAP_KNOTS,
            super::common::PER_GEAR_SHIFT,
        );
        super::common::race_bound_settings(&sc, &rules, &space)
    } else {
        let mut s = super::common::lap_bound_settings(&sc);
        s.attacks = attacks;
        s.soc_reserve = 0.0;
        s
    };
    s.grid_step_m = a.grid_m;
    if let Some(r) = a.soc_reserve {
        s.soc_reserve = r;
    }
    s.cornering = !a.no_cornering;
    if let Some(wh) = a.budget_wh {
        s.energy_budget_j = Some(wh * 3600.0);
    }
    if let Some(c) = a.cap_a {
        s.battery_current_cap_a = c;
    }
    let problem =
        BoundProblem::new(&sc.car, &sc.track, &s).map_err(|e| bad("bound", e.to_string()))?;
    let r = problem.solve()?;
    let partition = if a.partition_solves > 1 && r.solution.is_some() {
        use evlap::opt::bound::partition::{PartitionSettings, partition_bound};
        let ps = PartitionSettings {
            max_solves: a.partition_solves,
            ..PartitionSettings::default()
        };
        partition_bound(&sc.car, &sc.track, &s, &ps, &|_, _| {})?
    } else {
        None
    };

    use evlap::opt::bound::tighten::{TightenSettings, tightened_bound};
    use evlap::opt::dp::bound::{BatteryBoundSettings, floored_bound};
    // A car that cannot count has no battery-aware floors: the tightening then runs without.
    let floored = |ts: &TightenSettings| match floored_bound(
        &sc.car,
        &sc.track,
        &problem,
        ts,
        &BatteryBoundSettings::default(),
        &|_, _| {},
    ) {
        Err(evlap::opt::bound::BoundError::Car(_)) if ts.rounds > 0 => {
            tightened_bound(&sc.car, &sc.track, &problem, ts, &|_, _| {})
        }
        Err(evlap::opt::bound::BoundError::Car(_)) => Ok(None),
        r => r,
    };
    let tightened = if a.tighten_solves > 1 && r.solution.is_some() {
        let ts = TightenSettings::within(a.tighten_solves, problem.checkpoints().len());
        if ts.trials == 0 {
            None
        } else if a.no_battery_bound {
            tightened_bound(&sc.car, &sc.track, &problem, &ts, &|_, _| {})?
        } else {
            floored(&ts)?
        }
    } else {
        None
    };
    let floors_only = if a.floor_trials > 0 && !a.no_battery_bound && r.solution.is_some() {
        floored(&TightenSettings {
            trials: a.floor_trials,
            rounds: 0,
            ..TightenSettings::default()
        })?
    } else {
        None
    };

    let battery = if a.no_battery_bound {
        None
    } else {
        use evlap::opt::dp::bound::battery_bound;
        // A car that cannot count at all has no battery-aware bound; the convex one says why.
        match battery_bound(&sc.car, &sc.track, &s, &BatteryBoundSettings::default()) {
            Ok(b) => Some(b),
            Err(evlap::opt::bound::BoundError::Car(why)) => {
                eprintln!("battery-aware bound: none ({why})");
                None
            }
            Err(e) => return Err(e.into()),
        }
    };
    let reported_bound_s = [
        r.solution.as_ref().map(|x| x.total_time_s),
        partition.as_ref().map(|p| p.time_s),
        tightened.as_ref().map(|t| t.time_s),
        floors_only.as_ref().map(|t| t.time_s),
        battery.as_ref().map(|b| b.time_s),
    ]
    .into_iter()
    .flatten()
    .reduce(f64::max);
    let rep = BoundReport {
        scenario: &sc.file.name,
        settings: &s,
        relaxed_car: &problem.car,
        result: &r,
        partition: partition.as_ref(),
        tightened: tightened.as_ref(),
        floored: floors_only.as_ref(),
        battery: battery.as_ref(),
        reported_bound_s,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", text(&sc, &problem, &r));
        if let Some(p) = &partition {
            println!(
                "  partitioned on the charge drawn: {:.1} s ({}), {} solves in {:.1} s ({} pieces open, {} closed)",
                p.time_s,
                evlap::report::format::mmss(p.time_s),
                p.solves,
                p.wall_s,
                p.open_pieces,
                p.closed_pieces
            );
        }
        if let Some(t) = &tightened {
            println!(
                "  tightened by the charge of races of at most {:.1} s: {:.1} s ({}), {} solves in {:.1} s",
                t.cap_s,
                t.time_s,
                evlap::report::format::mmss(t.time_s),
                t.solves,
                t.wall_s
            );
        }
        if let Some(t) = &floors_only {
            println!(
                "  with the battery-aware floors of races of at most {:.1} s: {:.1} s ({}), {} solves in {:.1} s",
                t.cap_s,
                t.time_s,
                evlap::report::format::mmss(t.time_s),
                t.solves,
                t.wall_s
            );
        }
        if let Some(b) = &battery {
            println!(
                "  battery-aware bound: {:.1} s ({}), {} ceilings in {:.1} s (SOC held at the start's: {:.1} s; final SOC at most {:.3})",
                b.time_s,
                evlap::report::format::mmss(b.time_s),
                b.solves,
                b.wall_s,
                b.soc_held_s,
                b.final_soc_max
            );
        }
        if let Some(t) = reported_bound_s {
            println!(
                "  reported bound (the best of these): {t:.1} s ({})",
                evlap::report::format::mmss(t)
            );
        }
    }
    if let Some(dir) = &a.out {
        results::create_dir(dir)?;
        results::write_json(&dir.join("bound.json"), &rep)?;
        results::write_atomic(&dir.join("bound_profile.csv"), profile_csv(&r)?.as_bytes())
            .context("writing the bound's speed profile")?;
        if !a.json {
            println!("  wrote {}", dir.display());
        }
    }
    Ok(())
}

fn text(sc: &Scenario, p: &BoundProblem, r: &BoundResult) -> String {
    let mut o = String::new();
    let s = &p.settings;
    let _ = writeln!(
        o,
        "{} — lower bound, {} attack{}, {:.2} m grid ({} segments), {} start",
        sc.file.name,
        s.attacks,
        if s.attacks == 1 { "" } else { "s" },
        p.grid.step_m,
        p.grid.segments.len(),
        match s.start {
            evlap::opt::bound::BoundStart::Standing => "standing".to_string(),
            evlap::opt::bound::BoundStart::Flying { speed_mps } =>
                format!("flying {:.1} km/h", speed_mps * 3.6),
        }
    );
    let _ = writeln!(
        o,
        "  status {}   {} iterations   solve {:.3} s (setup {:.3} s)   {} variables, {} rows",
        r.status.as_str(),
        r.iterations,
        r.solve_time_s,
        r.setup_time_s,
        r.variables,
        r.constraints
    );
    if let Some(x) = r.stuck_at_m {
        let _ = writeln!(
            o,
            "  the car cannot get past {x:.0} m under the current cap"
        );
    }
    let Some(sol) = &r.solution else {
        return o;
    };
    let _ = writeln!(
        o,
        "  bound {:.1} s ({})",
        sol.total_time_s,
        evlap::report::format::mmss(sol.total_time_s)
    );
    for (i, at) in sol.attacks.iter().enumerate() {
        let _ = writeln!(
            o,
            "    attack {}: {:.1} s ({}), mean {:.1} km/h, {:.2} Wh, {:.3} Ah",
            i + 1,
            at.time_s,
            evlap::report::format::mmss(at.time_s),
            p.grid.nodes_m[p.grid.nodes_m.len() - 1] / at.time_s * 3.6,
            at.energy_j / 3600.0,
            at.charge_c / 3600.0
        );
    }
    let _ = writeln!(
        o,
        "  energy {:.2} of {:.2} Wh: {}   (dual {:.3} s per Wh)",
        sol.energy_j / 3600.0,
        r.energy_budget_j / 3600.0,
        if sol.energy_budget_binds {
            "the budget binds"
        } else {
            "the budget does not bind"
        },
        sol.time_per_energy_s_per_j * 3600.0
    );
    let _ = writeln!(
        o,
        "  charge {:.3} of {:.3} Ah (SOC {:.2} → reserve {:.2}): {}   (dual {:.3} s per Ah)",
        sol.charge_c / 3600.0,
        r.charge_budget_c / 3600.0,
        s.initial_soc,
        s.soc_reserve,
        if sol.charge_budget_binds {
            "binds"
        } else {
            "does not bind"
        },
        sol.time_per_charge_s_per_c * 3600.0
    );
    let _ = writeln!(
        o,
        "  battery-current cap {:.2} A, peak battery power {:.0} W, speed ceiling max {:.1} km/h",
        p.car.battery_current_cap_a,
        p.car.battery_power_max_w,
        p.grid.speed_max_mps * 3.6
    );
    if s.breaker_heat_limit {
        let _ = writeln!(
            o,
            "  breaker heat up to {:.2} of the trip heat, {}",
            s.breaker_heat_margin,
            if s.attacks == 1 {
                "from the scenario's start".to_string()
            } else if s.rest_s.is_finite() {
                format!("cooling {:.0} s between attacks", s.rest_s)
            } else {
                "every attack from a cold breaker".to_string()
            }
        );
    }
    o
}

fn profile_csv(r: &BoundResult) -> Result<String, csv::Error> {
    let mut o = CsvText::new(["attack", "distance_m", "speed_mps", "speed_kmh"])?;
    if let Some(sol) = &r.solution {
        for (i, at) in sol.attacks.iter().enumerate() {
            for (x, v) in sol.nodes_m.iter().zip(&at.node_speed_mps) {
                o.row([
                    (i + 1).to_string(),
                    x.to_string(),
                    v.to_string(),
                    (v * 3.6).to_string(),
                ])?;
            }
        }
    }
    o.finish()
}
