//! `evlap cycle`: drive an L7 scenario's cycle (or another one) and write the trace and summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use evlap::io::l7_scenario::L7Scenario;
use evlap::io::results;
use evlap::l7::sim::{CycleSummary, EnergyLedger, run_cycle};
use serde::Serialize;

/// Drive an L7 car over a driving cycle (WLTC class 1 by default).
///
/// The car: a half-car with pitch and bounce, Magic Formula tyres, a PMSM with regen and a Li-ion
/// pack. Writes trace.csv, summary.json and a copy of the scenario.
///
/// With --cycle the car follows that cycle (CSV: time_s,speed_kmh) with the scenario's PI gains.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// L7 scenario file (TOML), e.g. scenarios/l7-wltp1.toml.
    scenario: PathBuf,
    /// Driving cycle CSV (time_s,speed_kmh) to follow instead of the scenario's.
    #[arg(long)]
    cycle: Option<PathBuf>,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    plots: super::common::PlotArgs,
}

/// What `summary.json` holds.
#[derive(Debug, Serialize)]
struct Summary<'a> {
    scenario: &'a str,
    #[serde(flatten)]
    figures: CycleSummary,
    /// Share of the energy drawn that came back, %.
    regen_share_pct: f64,
    /// Energy account, J: every power flow integrated over the run.
    energy_account_j: EnergyLedger,
    /// Change of kinetic, potential and elastic energy, J.
    mechanical_energy_change_j: f64,
    /// Axle work less the mechanical energy change and the road losses, J (integration error).
    mechanical_residual_j: f64,
    /// Integrator step, s.
    step_s: f64,
    /// Driver update period, s.
    control_period_s: f64,
    /// Body equations.
    body_model: evlap::l7::sim::BodyModel,
    /// Integrator steps.
    steps: u64,
    /// Newton iterations.
    newton_iterations: u64,
    /// Jacobians computed.
    jacobians: u64,
    /// Steps split because Newton did not converge.
    step_splits: u64,
    /// Steps accepted without convergence.
    newton_failures: u64,
    /// Wall time of the simulation, s.
    wall_time_s: f64,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let scenario = match &a.cycle {
        Some(c) => L7Scenario::load_with_cycle(&a.scenario, c)?,
        None => L7Scenario::load(&a.scenario)?,
    };
    let t0 = Instant::now();
    let run = run_cycle(
        &scenario.car,
        &scenario.driver,
        &scenario.settings,
        &scenario.start,
    );
    let wall = t0.elapsed().as_secs_f64();

    let out = a
        .out
        .clone()
        .unwrap_or_else(|| results::default_out_dir("cycle", &scenario.file.name));
    let _lock = evlap::io::run_folder::lock_folder(&out)?;
    results::create_dir(&out)?;
    let (names, cols): (Vec<&str>, Vec<&[f64]>) = run.trace.columns().into_iter().unzip();
    results::write_atomic(
        &out.join("trace.csv"),
        results::columns_csv(&names, &cols)?.as_bytes(),
    )?;
    let s = run.summary;
    let summary = Summary {
        scenario: &scenario.file.name,
        figures: s,
        regen_share_pct: if s.discharge_wh > 0.0 {
            100.0 * s.regen_wh / s.discharge_wh
        } else {
            0.0
        },
        energy_account_j: run.ledger,
        mechanical_energy_change_j: run.mechanical_end_j - run.mechanical_start_j,
        mechanical_residual_j: run.mechanical_residual_j(),
        step_s: run.settings.step_s,
        control_period_s: run.settings.control_period_s,
        body_model: run.settings.body_model,
        steps: run.solver.steps,
        newton_iterations: run.solver.iterations,
        jacobians: run.solver.jacobians,
        step_splits: run.solver.splits,
        newton_failures: run.solver.failures,
        wall_time_s: wall,
    };
    results::write_json(&out.join("summary.json"), &summary)?;
    results::write_atomic(&out.join("scenario.toml"), scenario.text.as_bytes())
        .context("copying the scenario")?;
    if let Some(format) = a.plots.format() {
        let fig = evlap::plot::cycle::CyclePlot {
            title: format!(
                "{} — {:.3} km in {:.0} s, {:.1} Wh/km, SOC {:.3} → {:.3}, {}",
                scenario.file.name,
                s.distance_km,
                s.duration_s,
                s.wh_per_km,
                s.soc_start,
                s.soc_end,
                s.status.as_str()
            ),
            trace: &run.trace,
        };
        evlap::plot::save(
            &fig,
            &evlap::plot::picture_path(&out.join("trace.csv"), format),
        )?;
    }

    println!("{} — {}", scenario.file.name, scenario.path.display());
    println!(
        "  status {}   {:.0} s   {:.3} km (reference {:.3} km)",
        s.status.as_str(),
        s.duration_s,
        s.distance_km,
        s.reference_distance_km
    );
    println!(
        "  energy {:.1} Wh net = {:.1} Wh/km   drawn {:.1} Wh, regenerated {:.1} Wh ({:.1} %)",
        s.energy_wh, s.wh_per_km, s.discharge_wh, s.regen_wh, summary.regen_share_pct
    );
    println!(
        "  speed error RMS {:.2} km/h (max {:.2})   pitch max {:.2}°   bounce max {:.1} mm   SOC {:.3} → {:.3}",
        s.rms_speed_error_kmh,
        s.max_abs_speed_error_kmh,
        s.max_abs_pitch_deg,
        s.max_abs_bounce_mm,
        s.soc_start,
        s.soc_end
    );
    println!(
        "  battery {:.1} A max, {:.1} A charge max, {:.1} V min",
        s.max_battery_current_a, s.max_charge_current_a, s.min_battery_voltage_v
    );
    println!(
        "  simulated {} steps of {} s in {:.2} s; wrote {}",
        run.solver.steps,
        run.settings.step_s,
        wall,
        out.display()
    );
    if run.solver.failures > 0 {
        println!(
            "  note: {} steps were accepted without Newton convergence",
            run.solver.failures
        );
    }
    Ok(())
}
