//! `evlap dp`: dynamic-programming optimal control of one attack, raced by the simulator.

use std::path::{Path, PathBuf};
use std::time::Instant;

use evlap::io::results::{CsvText, create_dir, write_json};
use evlap::io::strategy_file::strategy_toml;
use evlap::io::{InputError, Scenario};
use evlap::opt::dp::export::{ExportSettings, to_strategy};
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
/// dp_profile.csv and dp.json. The SOC carried over between attacks is not modelled: one attack.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/kv40-race.toml.
    scenario: PathBuf,
    /// Stage length, m (1–5 m is sensible).
    #[arg(long, default_value_t = 2.0)]
    grid_m: f64,
    /// Speed grid step, m/s.
    #[arg(long, default_value_t = 0.1)]
    speed_step_mps: f64,
    /// Current levels above coasting, each a fraction of the controller's motor-current rating.
    #[arg(long, default_value_t = 20)]
    levels: usize,
    /// Battery-current cap, A (default: the controller's battery-current limit).
    #[arg(long)]
    cap_a: Option<f64>,
    /// Largest number of SOC iterations.
    #[arg(long, default_value_t = 6)]
    iterations: usize,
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

#[derive(serde::Serialize)]
struct Summary {
    scenario: String,
    grid_m: f64,
    speed_step_mps: f64,
    levels: usize,
    cap_a: f64,
    shift_rules: bool,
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

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let mut s = DpSettings::new(&sc.car, sc.race.initial_soc, sc.sim.dt_s);
    s.stage_m = a.grid_m;
    s.speed_step_mps = a.speed_step_mps;
    s.levels = a.levels;
    s.max_iterations = a.iterations;
    if let Some(c) = a.cap_a {
        if !(c.is_finite() && c >= 0.0) {
            return Err(bad("--cap-a", format!("must be ≥ 0, got {c}")));
        }
        s.cap_a = c;
    }
    if !(a.grid_m > 0.0 && a.grid_m <= 50.0) {
        return Err(bad(
            "--grid-m",
            format!("must be in (0, 50], got {}", a.grid_m),
        ));
    }
    if !(a.speed_step_mps > 0.0 && a.speed_step_mps <= 2.0) {
        return Err(bad(
            "--speed-step-mps",
            format!("must be in (0, 2], got {}", a.speed_step_mps),
        ));
    }
    if a.levels == 0 {
        return Err(bad("--levels", "must be ≥ 1".into()));
    }
    if !(a.tau_step_s > 0.0 && a.tau_step_s <= 1.0) {
        return Err(bad(
            "--tau-step-s",
            format!("must be in (0, 1], got {}", a.tau_step_s),
        ));
    }
    let t0 = Instant::now();
    let (sol, shifts) = if a.shift_rules {
        let mut r = ShiftRules::from_timing(&sc.car.shift_timing);
        r.tau_step_s = a.tau_step_s;
        if let Some(j) = a.max_jump_gears {
            if j == 0 {
                return Err(bad("--max-jump-gears", "must be ≥ 1".into()));
            }
            r.max_step_gears = j;
        }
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
        a.grid_m, a.speed_step_mps, sol.grid_points, sol.controls, s.cap_a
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
            sol.time_s, a.grid_m, a.speed_step_mps, lap.lap_time_s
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
                scenario: sc.file.name.clone(),
                grid_m: a.grid_m,
                speed_step_mps: a.speed_step_mps,
                levels: a.levels,
                cap_a: s.cap_a,
                shift_rules: a.shift_rules,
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
