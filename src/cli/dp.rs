//! `evlap dp`: dynamic-programming optimal control of one attack, raced by the simulator.

use std::path::{Path, PathBuf};
use std::time::Instant;

use evlap::io::results::{CsvText, create_dir, write_json};
use evlap::io::strategy_file::strategy_toml;
use evlap::io::{InputError, Scenario};
use evlap::opt::dp::export::{ExportSettings, to_strategy};
use evlap::opt::dp::race::{PriceSearch, RaceDp, RaceDpSettings, RacePrices};
use evlap::opt::dp::seed::seed_settings;
use evlap::opt::dp::{DpSettings, ShiftRules, solve_lap, solve_lap_with_rules};
use evlap::sim::race::run_race;

/// Solve one standing attack by dynamic programming on the scenario's own physics, and race the
/// solution as a strategy.
///
/// Stages of --grid-m metres; the state is the speed on a grid of --speed-step-mps; the controls
/// are coasting or a motor-current demand of k/--levels of the controller's rating in any gear
/// (free shifts, no shift pause; with --shift-rules the scenario's shift rules, the gear and the
/// time since the last shift in the state); above the cornering envelope the simulator's
/// automatic brake.
/// The battery is taken at the SOC along the solution, iterated.
/// The solution then becomes a strategy (current cap and target by distance, a gear section per
/// gear run) that the ordinary race simulator drives for one lap (the upper bound). Prints both
/// times and the solve time; with --out writes dp_strategy.toml (for `evlap race --lap`),
/// dp_profile.csv and dp.json.
///
/// With --race: the scenario's whole race (its [race] rules: attacks, rests, the SOC and the
/// breaker's heat carried over, the SOC reserve, no trip). Each attack's DP adds prices to the
/// stage time: seconds per A·h drawn (the charge price, split across the attacks by a tilt: the
/// first pays more, the last less) and seconds per unit of ∫(I/I_rated)² dt, what heats the
/// breaker; the controller's I²t limiter is applied along the solution. The prices are searched
/// (a scan, then a compass search, 24 trials), each trial raced in the race simulator, each attack
/// with its own exported strategy, and the fastest race that counts is kept; --charge-price
/// (with --heat-price, --tilt) races one price set instead. With --out: race_dp_strategy.toml
/// (one strategy file for `evlap race --strategy`, each attack with its own targets, caps and
/// shift sections: it races the race DP's race), race_dp_attack1..N.toml (each attack's own)
/// and race_dp.json. --race defaults to the
/// seed grid (5 m × 0.2 m/s, 10 levels, 2 SOC passes) and to the largest cap `evlap optimise`
/// searches. Exit 1 (after writing the results) if no trial's race counts, or with
/// --charge-price if its race does not.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/kv40-race.toml.
    scenario: PathBuf,
    /// Stage length, m (1–5 m is sensible) [default: 2; with --race 5].
    #[arg(long)]
    grid_m: Option<f64>,
    /// Speed grid step, m/s [default: 0.1; with --race 0.2].
    #[arg(long)]
    speed_step_mps: Option<f64>,
    /// Current levels above coasting, each a fraction of the controller's motor-current rating
    /// [default: 20; with --race 10].
    #[arg(long)]
    levels: Option<usize>,
    /// Battery-current cap, A (default: the controller's battery-current limit; with --race the
    /// largest cap `evlap optimise` searches).
    #[arg(long)]
    cap_a: Option<f64>,
    /// Largest number of SOC iterations [default: 6; with --race 2].
    #[arg(long)]
    iterations: Option<usize>,
    /// Solve the scenario's race (all its attacks under its race rules) with prices on charge
    /// and heat, searched by racing the strategies (see above).
    #[arg(long)]
    race: bool,
    /// With --race: solve at this charge price, s per A·h drawn, instead of searching the prices
    /// (with --heat-price and --tilt, default 0).
    #[arg(long)]
    charge_price: Option<f64>,
    /// With --race and --charge-price: the heat price, s per unit of ∫(I/I_rated)² dt.
    #[arg(long, requires = "charge_price")]
    heat_price: Option<f64>,
    /// With --race and --charge-price: the attack split of the charge price, attack a of A pays
    /// λq·(1 + tilt·(A−1−2a)/(A−1)) (0: the same price in every attack).
    #[arg(long, requires = "charge_price", allow_hyphen_values = true)]
    tilt: Option<f64>,
    /// Obey the scenario's shift rules: the gear and the time since the last shift become part
    /// of the state; a shift pauses the drive for the scenario's shift.duration_s, shifts are at
    /// least shift.min_interval_s apart, and move one gear at a time. Without it any gear at any
    /// time, no pause (free shifts).
    #[arg(long)]
    shift_rules: bool,
    /// Most gears one shift may move, with --shift-rules (default: the scenario's; 1 is one
    /// gear at a time).
    #[arg(long)]
    max_jump_gears: Option<usize>,
    /// Grid step of the time since the last shift, s (with --shift-rules).
    #[arg(long, default_value_t = 0.1)]
    tau_step_s: f64,
    /// Keep the scenario's shift thresholds in the raced strategy instead of the DP's gears.
    #[arg(long)]
    scenario_shifts: bool,
    /// Shortest run of one gear kept in the raced strategy, m (shorter runs keep the gear
    /// before: fewer shifts, each a pause without drive).
    #[arg(long, default_value_t = 20.0)]
    min_gear_run_m: f64,
    /// Output folder for dp_strategy.toml, dp_profile.csv and dp.json.
    #[arg(long)]
    out: Option<PathBuf>,
}

fn bad(flag: &str, msg: String) -> anyhow::Error {
    InputError::at(Path::new("command line"), flag, msg).into()
}

/// The settings both summaries start with.
#[derive(serde::Serialize)]
struct Setup {
    scenario: String,
    grid_m: f64,
    speed_step_mps: f64,
    levels: usize,
    cap_a: f64,
    shift_rules: bool,
}

impl Setup {
    fn of(sc: &Scenario, s: &DpSettings, shift_rules: bool) -> Self {
        Self {
            scenario: sc.file.name.clone(),
            grid_m: s.stage_m,
            speed_step_mps: s.speed_step_mps,
            levels: s.levels,
            cap_a: s.cap_a,
            shift_rules,
        }
    }
}

#[derive(serde::Serialize)]
struct Summary {
    #[serde(flatten)]
    setup: Setup,
    shifts: Option<usize>,
    grid_points: usize,
    controls: usize,
    dp_time_s: f64,
    iteration_times_s: Vec<f64>,
    charge_ah: f64,
    energy_wh: f64,
    final_soc: f64,
    solve_s: f64,
    raced_time_s: f64,
    raced_status: String,
    raced_feasible: bool,
}

/// The DP's settings and shift rules from the flags (checked).
fn settings(a: &Args, sc: &Scenario) -> anyhow::Result<(DpSettings, Option<ShiftRules>)> {
    let mut s = if a.race {
        seed_settings(&sc.car, sc.race.initial_soc, sc.sim.dt_s)
    } else {
        DpSettings::new(&sc.car, sc.race.initial_soc, sc.sim.dt_s)
    };
    s.stage_m = a.grid_m.unwrap_or(s.stage_m);
    s.speed_step_mps = a.speed_step_mps.unwrap_or(s.speed_step_mps);
    s.levels = a.levels.unwrap_or(s.levels);
    s.max_iterations = a.iterations.unwrap_or(s.max_iterations);
    if a.race {
        s.cap_a = race_cap_a(sc);
    }
    if let Some(c) = a.cap_a {
        if !(c.is_finite() && c >= 0.0) {
            return Err(bad("--cap-a", format!("must be ≥ 0, got {c}")));
        }
        s.cap_a = c;
    }
    if !(s.stage_m > 0.0 && s.stage_m <= 50.0) {
        return Err(bad(
            "--grid-m",
            format!("must be in (0, 50], got {}", s.stage_m),
        ));
    }
    if !(s.speed_step_mps > 0.0 && s.speed_step_mps <= 2.0) {
        return Err(bad(
            "--speed-step-mps",
            format!("must be in (0, 2], got {}", s.speed_step_mps),
        ));
    }
    if s.levels == 0 {
        return Err(bad("--levels", "must be ≥ 1".into()));
    }
    if !(a.tau_step_s > 0.0 && a.tau_step_s <= 1.0) {
        return Err(bad(
            "--tau-step-s",
            format!("must be in (0, 1], got {}", a.tau_step_s),
        ));
    }
    for (flag, v) in [
        ("--charge-price", a.charge_price),
        ("--heat-price", a.heat_price),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v >= 0.0)
        {
            return Err(bad(flag, format!("must be ≥ 0, got {v}")));
        }
    }
    if let Some(t) = a.tilt
        && !(t > -1.0 && t < 1.0)
    {
        return Err(bad("--tilt", format!("must be in (-1, 1), got {t}")));
    }
    let rules = if a.shift_rules {
        let mut r = ShiftRules::from_timing(&sc.car.shift_timing);
        r.tau_step_s = a.tau_step_s;
        if let Some(j) = a.max_jump_gears {
            if j == 0 {
                return Err(bad("--max-jump-gears", "must be ≥ 1".into()));
            }
            r.max_step_gears = j;
        }
        Some(r)
    } else {
        None
    };
    Ok((s, rules))
}

/// The largest battery-current cap `evlap optimise` searches for the scenario's race, A.
fn race_cap_a(sc: &Scenario) -> f64 {
    super::common::default_space(
        sc,
        sc.race.attacks,
        2,
        2,
        evlap::opt::strategy::ShiftSpace::Fixed(sc.strategy.shift.clone()),
    )
    .largest_cap_a()
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let (s, rules) = settings(&a, &sc)?;
    if a.race {
        return run_race_dp(&a, &sc, s, rules);
    }
    let t0 = Instant::now();
    let (sol, shifts) = if let Some(r) = rules {
        let rs = solve_lap_with_rules(&sc.car, &sc.track, &s, &r)?;
        (rs.solution, Some(rs.shifts))
    } else {
        (solve_lap(&sc.car, &sc.track, &s)?, None)
    };
    let solve_s = t0.elapsed().as_secs_f64();

    let export = ExportSettings {
        gear_sections: !a.scenario_shifts,
        min_gear_run_m: a.min_gear_run_m,
        ..ExportSettings::default()
    };
    let strategy = to_strategy(&sol, sc.track.length_m, &sc.strategy.shift, 1, &export);
    let rules = sc.lap_rules();
    let (_, outcome) = run_race(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy.attack_strategies(),
        &rules,
    );
    let lap = &outcome.attacks[0];
    println!(
        "{} — dynamic programme, one standing attack from SOC {:.3}",
        sc.file.name, s.soc_start
    );
    println!(
        "  grid {} m × {} m/s ({} speeds, {} controls), cap {} A",
        s.stage_m, s.speed_step_mps, sol.grid_points, sol.controls, s.cap_a
    );
    let rule_note = if a.shift_rules {
        "the scenario's shift rules"
    } else {
        "free shifts"
    };
    println!("  shifting        {rule_note}");
    let its: Vec<String> = sol
        .iteration_times_s
        .iter()
        .map(|t| format!("{t:.2}"))
        .collect();
    println!(
        "  DP lap          {:.2} s  (SOC iterations: {} s)",
        sol.time_s,
        its.join(", ")
    );
    if let Some(sh) = &shifts {
        let seq: Vec<String> = sh
            .iter()
            .map(|x| format!("{}→{}@{:.0}", x.from + 1, x.to + 1, x.distance_m))
            .collect();
        println!("  shift rules     {} shifts: {}", sh.len(), seq.join(" "));
    }
    println!(
        "  charge          {:.4} A·h, {:.2} W·h, final SOC {:.4}",
        sol.charge_c / 3600.0,
        sol.energy_j / 3600.0,
        sol.final_soc
    );
    println!(
        "  raced strategy  {:.2} s  ({}{})",
        lap.lap_time_s,
        lap.status.as_str(),
        if outcome.feasible() {
            ""
        } else {
            ", breaks a rule"
        }
    );
    println!("  solve time      {solve_s:.2} s");

    if let Some(out) = &a.out {
        create_dir(out)?;
        let note = format!(
            "evlap dp: DP lap {:.2} s on a {} m × {} m/s grid, raced {:.2} s",
            sol.time_s, s.stage_m, s.speed_step_mps, lap.lap_time_s
        );
        std::fs::write(
            out.join("dp_strategy.toml"),
            strategy_toml(&strategy, &note),
        )?;
        let mut csv = CsvText::new([
            "distance_m",
            "speed_mps",
            "time_s",
            "soc",
            "gear",
            "demand_a",
            "battery_current_a",
            "battery_voltage_v",
        ])?;
        for st in &sol.stages {
            csv.row([
                st.distance_m.to_string(),
                st.speed_mps.to_string(),
                st.time_s.to_string(),
                st.soc.to_string(),
                st.gear.map_or(0, |g| g + 1).to_string(),
                st.demand_a.to_string(),
                st.battery_current_a.to_string(),
                st.battery_voltage_v.to_string(),
            ])?;
        }
        std::fs::write(out.join("dp_profile.csv"), csv.finish()?)?;
        write_json(
            &out.join("dp.json"),
            &Summary {
                setup: Setup::of(&sc, &s, a.shift_rules),
                shifts: shifts.as_ref().map(Vec::len),
                grid_points: sol.grid_points,
                controls: sol.controls,
                dp_time_s: sol.time_s,
                iteration_times_s: sol.iteration_times_s.clone(),
                charge_ah: sol.charge_c / 3600.0,
                energy_wh: sol.energy_j / 3600.0,
                final_soc: sol.final_soc,
                solve_s,
                raced_time_s: lap.lap_time_s,
                raced_status: lap.status.as_str().into(),
                raced_feasible: outcome.feasible(),
            },
        )?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct RaceSummary {
    #[serde(flatten)]
    setup: Setup,
    prices: RacePrices,
    dp_time_s: f64,
    dp_attack_times_s: Vec<f64>,
    dp_final_soc: f64,
    raced_time_s: f64,
    raced_attack_times_s: Vec<f64>,
    raced_soc_end: f64,
    raced_max_breaker_heat: f64,
    raced_feasible: bool,
    file_raced_time_s: f64,
    file_raced_feasible: bool,
    solve_s: f64,
    trials: Vec<evlap::opt::dp::race::TrialSummary>,
}

/// What `evlap dp --race` writes when no trial's race counts.
#[derive(serde::Serialize)]
struct NoRaceSummary {
    #[serde(flatten)]
    setup: Setup,
    raced_feasible: bool,
    solve_s: f64,
    trials: Vec<evlap::opt::dp::race::TrialSummary>,
}

/// `evlap dp --race`: the race DP with its price search.
fn run_race_dp(
    a: &Args,
    sc: &Scenario,
    s: DpSettings,
    rules: Option<ShiftRules>,
) -> anyhow::Result<()> {
    let search = PriceSearch::default();
    let settings = RaceDpSettings {
        dp: s,
        shift_rules: rules,
        export: ExportSettings {
            gear_sections: !a.scenario_shifts,
            min_gear_run_m: a.min_gear_run_m,
            ..ExportSettings::default()
        },
        search,
    };
    let kernel = sc.kernel();
    let dp = RaceDp {
        car: &sc.car,
        track: &sc.track,
        kernel: &kernel,
        race: &sc.race,
        base: &sc.strategy.shift,
        settings: &settings,
    };
    let t0 = Instant::now();
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .expect("template"),
    );
    let count = std::cell::Cell::new(0usize);
    let result = if let Some(q) = a.charge_price {
        let t = dp.trial(RacePrices {
            charge_s_per_ah: q,
            heat_s_per_k2s: a.heat_price.unwrap_or(0.0),
            tilt: a.tilt.unwrap_or(0.0),
        })?;
        evlap::opt::dp::race::RaceDpResult {
            trials: vec![t.summary()],
            best: Some(t),
        }
    } else {
        dp.search(&|t, best| {
            count.set(count.get() + 1);
            bar.set_message(format!(
                "trial {}: λq {:.1} s/Ah, λh {:.3}, tilt {:.2}: raced {:.1} s{}; best {:.1} s",
                count.get(),
                t.prices.charge_s_per_ah,
                t.prices.heat_s_per_k2s,
                t.prices.tilt,
                t.raced_time_s,
                if t.counts { "" } else { " (does not count)" },
                best
            ));
            bar.tick();
        })
    };
    bar.finish_and_clear();
    let solve_s = t0.elapsed().as_secs_f64();
    println!(
        "{} — race DP: {} attacks under the race rules, prices on charge and heat",
        sc.file.name, sc.race.attacks
    );
    println!(
        "  grid {} m × {} m/s, {} levels, cap {:.2} A, {}",
        s.stage_m,
        s.speed_step_mps,
        s.levels,
        s.cap_a,
        if rules.is_some() {
            "the scenario's shift rules"
        } else {
            "free shifts"
        }
    );
    println!(
        "  trials (λq s/A·h, λh s per k²·s, tilt: DP race s, DP final SOC, raced s, file raced s)"
    );
    for t in &result.trials {
        let mark = |c: bool| if c { " " } else { "✗" };
        println!(
            "    {:8.1} {:6.3} {:5.2}: {:8.1} {:6.3} {:8.1}{} {:8.1}{}",
            t.prices.charge_s_per_ah,
            t.prices.heat_s_per_k2s,
            t.prices.tilt,
            t.dp_time_s,
            t.dp_final_soc,
            t.raced_time_s,
            mark(t.counts),
            t.file_raced_time_s,
            mark(t.file_counts),
        );
    }
    println!("    (✗: the race does not count)");
    let Some(best) = &result.best else {
        println!("  solve time      {solve_s:.2} s");
        if let Some(out) = &a.out {
            create_dir(out)?;
            write_json(
                &out.join("race_dp.json"),
                &NoRaceSummary {
                    setup: Setup::of(sc, &s, rules.is_some()),
                    raced_feasible: false,
                    solve_s,
                    trials: result.trials.clone(),
                },
            )?;
            println!("wrote {}", out.display());
        }
        // As `evlap race` and `evlap optimise` fail a plan that does not count (exit 1).
        return Err(anyhow::anyhow!(
            "the race DP found no race that counts ({} trials{})",
            result.trials.len(),
            a.out.as_ref().map_or(String::new(), |o| format!(
                ", in {}",
                o.join("race_dp.json").display()
            ))
        ));
    };
    let o = &best.exact_outcome;
    let times = |v: Vec<f64>| {
        v.iter()
            .map(|t| format!("{t:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let dp_times: Vec<f64> = best.attacks.iter().map(|x| x.time_s).collect();
    let raced: Vec<f64> = o.attacks.iter().map(|x| x.lap_time_s).collect();
    let heat = o
        .attacks
        .iter()
        .map(|x| x.max_breaker_heat)
        .fold(0.0, f64::max);
    println!(
        "  prices          λq {:.1} s/A·h (tilt {:.2}), λh {:.3} s per k²·s",
        best.prices.charge_s_per_ah, best.prices.tilt, best.prices.heat_s_per_k2s
    );
    println!(
        "  DP race         {:.2} s  (attacks {} s), final SOC {:.3}",
        best.dp_time_s(),
        times(dp_times.clone()),
        best.dp_final_soc()
    );
    println!(
        "  raced           {:.2} s  (attacks {} s, each its own strategy), final SOC {:.3}, breaker heat {:.0} %{}",
        o.total_time_s,
        times(raced.clone()),
        o.soc_end(),
        100.0 * heat,
        if o.feasible() { "" } else { ", breaks a rule" }
    );
    let e = &best.outcome;
    println!(
        "  as one strategy file {:.2} s  (attacks {} s){}",
        e.total_time_s,
        times(e.attacks.iter().map(|x| x.lap_time_s).collect()),
        if e.feasible() { "" } else { ", breaks a rule" }
    );
    println!("  solve time      {solve_s:.2} s");
    if let Some(out) = &a.out {
        create_dir(out)?;
        let note = format!(
            "evlap dp --race: raced {:.2} s at λq {:.1} s/Ah (tilt {:.2}), λh {:.3}",
            o.total_time_s,
            best.prices.charge_s_per_ah,
            best.prices.tilt,
            best.prices.heat_s_per_k2s
        );
        std::fs::write(
            out.join("race_dp_strategy.toml"),
            strategy_toml(&best.strategy, &note),
        )?;
        for (i, sol) in best.attacks.iter().enumerate() {
            let own = to_strategy(
                sol,
                sc.track.length_m,
                &sc.strategy.shift,
                1,
                &settings.export,
            );
            std::fs::write(
                out.join(format!("race_dp_attack{}.toml", i + 1)),
                strategy_toml(&own, &format!("{note}: attack {} alone", i + 1)),
            )?;
        }
        write_json(
            &out.join("race_dp.json"),
            &RaceSummary {
                setup: Setup::of(sc, &s, rules.is_some()),
                prices: best.prices,
                dp_time_s: best.dp_time_s(),
                dp_attack_times_s: dp_times,
                dp_final_soc: best.dp_final_soc(),
                raced_time_s: o.total_time_s,
                raced_attack_times_s: raced,
                raced_soc_end: o.soc_end(),
                raced_max_breaker_heat: heat,
                raced_feasible: o.feasible(),
                file_raced_time_s: e.total_time_s,
                file_raced_feasible: e.feasible(),
                solve_s,
                trials: result.trials.clone(),
            },
        )?;
        println!("wrote {}", out.display());
    }
    // One price set (--charge-price) whose race does not count: a failed run (exit 1), its
    // results on disk to show why, as `evlap race` does.
    match o.violation {
        Some(v) => Err(anyhow::anyhow!(
            "the race DP's race does not count: {v}{}",
            a.out
                .as_ref()
                .map_or(String::new(), |o| format!(" (results in {})", o.display()))
        )),
        None => Ok(()),
    }
}
