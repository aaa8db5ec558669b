//! `evlap simulate`: one lap of a scenario with a full trace.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use evlap::io::{Scenario, results, tables};
use evlap::model::profile::Profile;
use evlap::sim::{LapRun, run_lap};
use serde::Serialize;

/// Simulate one lap of a scenario and write trace.csv, summary.json and a copy of the scenario.
///
/// The target speed is the scenario's own unless --target-speed-kmh or --target-table is given.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/kv40-race.toml.
    scenario: PathBuf,
    /// Constant target speed, km/h.
    #[arg(long, conflicts_with = "target_table")]
    target_speed_kmh: Option<f64>,
    /// Target-speed table (CSV: distance_m,target_speed_kmh) covering the whole lap.
    #[arg(long, conflicts_with = "strategy")]
    target_table: Option<PathBuf>,
    /// Strategy file (TOML, as `evlap optimise` writes): drive its attack --attack.
    #[arg(long, conflicts_with = "target_speed_kmh")]
    strategy: Option<PathBuf>,
    /// With --strategy: which attack's plan to drive (1-based).
    #[arg(long, default_value_t = 1, requires = "strategy", value_parser = super::common::whole_in::<1, 100>)]
    attack: usize,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    plots: super::common::PlotArgs,
}

/// What `summary.json` holds: the lap's summary, where its energy went, and how it was run.
#[derive(Debug, Serialize)]
pub struct SimulateSummary<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// The lap.
    #[serde(flatten)]
    pub lap: evlap::sim::LapSummary,
    /// Mean speed, km/h.
    pub mean_speed_kmh: f64,
    /// Work of the tractive force, W·h.
    pub wheel_work_wh: f64,
    /// Work against drag, W·h.
    pub aero_wh: f64,
    /// Work against rolling resistance, W·h.
    pub rolling_wh: f64,
    /// Net work against the grade, W·h.
    pub grade_wh: f64,
    /// Brake work, W·h.
    pub brake_wh: f64,
    /// Motor losses, W·h.
    pub motor_loss_wh: f64,
    /// Controller losses, W·h.
    pub controller_loss_wh: f64,
    /// Chain and hub losses, W·h.
    pub drivetrain_loss_wh: f64,
    /// Time step, s.
    pub dt_s: f64,
    /// Steps simulated.
    pub steps: usize,
    /// Wall time of the simulation, s.
    pub wall_time_s: f64,
}

const WH: f64 = 1.0 / 3600.0;

pub fn summary<'a>(scenario: &'a Scenario, run: &LapRun, wall_s: f64) -> SimulateSummary<'a> {
    let s = &run.summary;
    let t = &run.breakdown;
    SimulateSummary {
        scenario: &scenario.file.name,
        lap: *s,
        mean_speed_kmh: if s.lap_time_s > 0.0 {
            s.distance_m / s.lap_time_s * 3.6
        } else {
            0.0
        },
        wheel_work_wh: t.wheel_work_j * WH,
        aero_wh: t.aero_work_j * WH,
        rolling_wh: t.rolling_work_j * WH,
        grade_wh: t.grade_work_j * WH,
        brake_wh: t.brake_work_j * WH,
        motor_loss_wh: t.motor_loss_j * WH,
        controller_loss_wh: t.controller_loss_j * WH,
        drivetrain_loss_wh: t.drivetrain_loss_j * WH,
        dt_s: scenario.sim.dt_s,
        steps: run.trace.len().saturating_sub(1),
        wall_time_s: wall_s,
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let scenario = Scenario::load(&a.scenario)?;
    let mut strategy = scenario.strategy.clone();
    if let Some(v) = a.target_speed_kmh {
        if !(v.is_finite() && v > 0.0) {
            return Err(evlap::io::InputError::at(
                std::path::Path::new("command line"),
                "--target-speed-kmh",
                format!("must be > 0, got {v}"),
            )
            .into());
        }
        strategy.target_speed_mps = Profile::Constant(v / 3.6);
    }
    if let Some(p) = &a.target_table {
        strategy.target_speed_mps = tables::read_target_table(p, scenario.track.length_m)?;
    }
    if let Some(p) = &a.strategy {
        let attacks = scenario.race.attacks.max(a.attack);
        let load = |attacks| {
            evlap::io::strategy_file::load_strategy(
                p,
                scenario.car.drivetrain.gears(),
                scenario.track.length_m,
                attacks,
            )
        };
        // A race's plan, or a single lap's (`optimise --objective lap`). When neither reads, the
        // error that is not about the attack count says what is wrong with the file.
        let s = load(attacks).or_else(|race| {
            load(1).map_err(|lap| {
                if race.location.as_deref() == Some("attacks") {
                    lap
                } else {
                    race
                }
            })
        })?;
        anyhow::ensure!(
            a.attack >= 1 && a.attack <= s.attacks.len(),
            "--attack {} is not an attack of {} (1..{})",
            a.attack,
            p.display(),
            s.attacks.len()
        );
        strategy = s.attack(a.attack - 1);
    }
    let start = scenario.start_with(
        scenario.start.soc,
        scenario.start.breaker,
        &strategy.target_speed_mps,
    );
    let kernel = scenario.kernel();
    let t0 = Instant::now();
    let run = run_lap(
        &scenario.car,
        &scenario.track,
        &kernel,
        &scenario.car.params,
        &strategy,
        &start,
    );
    let wall = t0.elapsed().as_secs_f64();

    let out = a
        .out
        .clone()
        .unwrap_or_else(|| results::default_out_dir("simulate", &scenario.file.name));
    let _lock = evlap::io::run_folder::lock_folder(&out)?;
    results::create_dir(&out)?;
    results::write_atomic(
        &out.join("trace.csv"),
        results::trace_csv(&run.trace)?.as_bytes(),
    )?;
    let sum = summary(&scenario, &run, wall);
    results::write_json(&out.join("summary.json"), &sum)?;
    results::write_atomic(&out.join("scenario.toml"), scenario.text.as_bytes())
        .context("copying the scenario")?;
    let title = super::common::lap_title(&scenario, "simulate", &run.summary);
    super::common::plot_lap(&out.join("trace.csv"), &scenario, &run, title, a.plots)?;

    let s = &run.summary;
    println!("{} — {}", scenario.file.name, scenario.path.display());
    println!(
        "  status {}   lap {:.1} s ({})   mean {:.1} km/h",
        s.status.as_str(),
        s.lap_time_s,
        evlap::report::format::mmss(s.lap_time_s),
        sum.mean_speed_kmh
    );
    println!(
        "  energy {:.2} Wh   charge {:.3} Ah   SOC {:.3} → {:.3}",
        s.energy_wh, s.charge_ah, s.soc_start, s.soc_end
    );
    println!(
        "  max battery current {:.2} A   breaker heat max {:.2} (trips {})   min voltage {:.1} V   shifts {}",
        s.max_battery_current_a,
        s.max_breaker_heat,
        s.breaker_trips,
        s.min_battery_voltage_v,
        s.shifts
    );
    println!(
        "  simulated {} steps in {:.3} s; wrote {}",
        sum.steps,
        wall,
        out.display()
    );
    Ok(())
}
