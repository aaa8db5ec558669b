//! `evlap motor-map`: writes a torque map generated from a DC-motor model.

use std::path::PathBuf;

use evlap::io::{results, tables};
use evlap::model::motor::DcMotor;

/// Write a motor torque map generated from a DC-motor model.
///
/// The map (CSV, wide layout: rows are motor currents in A, columns motor speeds in rpm, cells
/// torque in N·m) follows T = K_t (I − I₀) − b ω. Defaults are the maxon RE 65, 48 V, 250 W
/// datasheet constants, the stand-in for the paper's Tokushudenso motor.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output CSV file.
    #[arg(long)]
    out: PathBuf,
    /// Torque constant K_t, N·m/A.
    #[arg(long, default_value_t = DcMotor::MAXON_RE65_48V.torque_constant_nm_per_a, value_parser = super::common::f64_in(0.0, true, 100.0))]
    kt_nm_per_a: f64,
    /// Back-EMF constant K_e, V·s/rad (recorded in the header; the map itself uses K_t).
    #[arg(long, default_value_t = DcMotor::MAXON_RE65_48V.back_emf_vs_per_rad, value_parser = super::common::f64_in(0.0, true, 100.0))]
    ke_vs_per_rad: f64,
    /// Terminal resistance R_a, Ω (recorded in the header).
    #[arg(long, default_value_t = DcMotor::MAXON_RE65_48V.armature_resistance_ohm, value_parser = super::common::f64_in(0.0, true, 1000.0))]
    ra_ohm: f64,
    /// No-load current I₀, A.
    #[arg(long, default_value_t = DcMotor::MAXON_RE65_48V.no_load_current_a, value_parser = super::common::f64_in(0.0, false, 1000.0))]
    i0_a: f64,
    /// Viscous friction b, N·m·s/rad.
    #[arg(long, default_value_t = DcMotor::MAXON_RE65_48V.viscous_friction_nms_per_rad, value_parser = super::common::f64_in(0.0, false, 10.0))]
    b_nms_per_rad: f64,
    /// Highest current row, A.
    #[arg(long, default_value_t = 30.0, value_parser = super::common::f64_in(0.0, true, 1e4))]
    max_current_a: f64,
    /// Current step, A.
    #[arg(long, default_value_t = 1.0, value_parser = super::common::f64_in(1e-3, false, 1e4))]
    current_step_a: f64,
    /// Highest speed column, rpm.
    #[arg(long, default_value_t = 4500.0, value_parser = super::common::f64_in(0.0, true, 1e5))]
    max_speed_rpm: f64,
    /// Speed step, rpm.
    #[arg(long, default_value_t = 100.0, value_parser = super::common::f64_in(0.01, false, 1e5))]
    speed_step_rpm: f64,
    /// Provenance line(s) for the header.
    #[arg(
        long,
        default_value = "maxon RE 65 (48 V, 250 W) datasheet constants; stand-in motor, REPRESENTATIVE (docs/model.md, Motor)."
    )]
    provenance: String,
}

/// Most rows or columns of a generated map.
const MAX_AXIS_POINTS: f64 = 10_000.0;

fn axis(max: f64, step: f64, name: &str) -> anyhow::Result<Vec<f64>> {
    let bad = |msg: String| -> anyhow::Error {
        evlap::io::InputError::at(
            std::path::Path::new("command line"),
            format!("--{name}"),
            msg,
        )
        .into()
    };
    if !(step > 0.0 && max > step) {
        return Err(bad("need a step > 0 and a maximum above it".into()));
    }
    let n = (max / step).round();
    if n > MAX_AXIS_POINTS {
        return Err(bad(format!(
            "{} points at this step: at most {MAX_AXIS_POINTS} (take a larger step)",
            evlap::io::ranges::short(n)
        )));
    }
    let n = n as usize;
    Ok((0..=n).map(|i| i as f64 * step).collect())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let model = DcMotor {
        torque_constant_nm_per_a: a.kt_nm_per_a,
        back_emf_vs_per_rad: a.ke_vs_per_rad,
        armature_resistance_ohm: a.ra_ohm,
        no_load_current_a: a.i0_a,
        viscous_friction_nms_per_rad: a.b_nms_per_rad,
    };
    let currents = axis(a.max_current_a, a.current_step_a, "max-current-a")?;
    let speeds = axis(a.max_speed_rpm, a.speed_step_rpm, "max-speed-rpm")?;
    let provenance = format!(
        "{}\nElectrical constants for the scenario: K_e = {} V s/rad, R_a = {} ohm.",
        a.provenance, a.ke_vs_per_rad, a.ra_ohm
    );
    let text = tables::motor_map_csv(&model, &currents, &speeds, &provenance)?;
    results::write_atomic(&a.out, text.as_bytes())?;
    println!(
        "wrote {} ({} currents × {} speeds)",
        a.out.display(),
        currents.len(),
        speeds.len()
    );
    Ok(())
}
