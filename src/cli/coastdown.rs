//! `evlap coastdown`: road load from coast-down runs.

use std::path::{Path, PathBuf};

use evlap::io::log::{ColumnMap, read_log_with};
use evlap::io::{InputError, Scenario, results};
use evlap::model::track::Track;
use evlap::opt::calibrate::DRIVE_OFF_A;
use evlap::opt::calibrate::coastdown::{RoadLoadFit, coast_runs, directions, fit, points};
use evlap::opt::calibrate::position::{GpsFrame, Road, positions};
use serde_json::json;

/// Fit the road load F(v) = A + B·v + C·v² to coast-down runs (SAE J2263-style): the drive off,
/// the car rolling down from speed, runs in both directions on the same road. Gives C_rr = A/(m g)
/// and C_d·A = 2C/ρ with 95 % confidence intervals, in calibration.json.
///
/// A run is a stretch of at least 10 s with the drive off (throttle 0, or battery current below
/// 0.2 A, or every sample if the log has neither) above 2 m/s. Directions come from the GPS, or
/// alternate run by run. The grade comes from --road.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Log file (CSV with a header; time_s and a speed column).
    log: PathBuf,
    /// Column map (TOML) for a logger whose columns have other names or units.
    #[arg(long)]
    columns: Option<PathBuf>,
    /// Scenario giving the mass, rotating inertia, air density, g and (for --road track) the
    /// track.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Mass with driver, kg (overrides the scenario's).
    #[arg(long)]
    mass_kg: Option<f64>,
    /// Air density, kg/m³ (overrides the scenario's; default 1.20).
    #[arg(long)]
    air_density_kgpm3: Option<f64>,
    /// The road: `flat:GRADE_PCT` (the grade in the first run's direction; the other direction
    /// sees its negative), `altitude` (the log's altitude_m) or `track` (the scenario's, with
    /// --gps-origin).
    #[arg(long, default_value = "flat", value_parser = super::calibrate::parse_road)]
    road: Road,
    /// GPS frame of the scenario's track (LAT,LON,ROTATION_DEG), for --road track.
    #[arg(long, value_parser = super::calibrate::parse_frame)]
    gps_origin: Option<GpsFrame>,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn coefficients(f: &RoadLoadFit) -> serde_json::Value {
    json!({
        "a_n": { "value": f.coefficients[0], "sigma": f.sigma(0) },
        "b_n_per_mps": { "value": f.coefficients[1], "sigma": f.sigma(1) },
        "c_n_per_mps2": { "value": f.coefficients[2], "sigma": f.sigma(2) },
        "points": f.points,
        "rms_n": f.rms_n,
    })
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = a.scenario.as_deref().map(Scenario::load).transpose()?;
    let cli = Path::new("command line");
    let mass_kg = a
        .mass_kg
        .or(sc.as_ref().map(|s| s.car.params.mass_kg))
        .ok_or_else(|| InputError::at(cli, "--mass-kg", "give the car's mass (or --scenario)"))?;
    if !(mass_kg.is_finite() && mass_kg > 0.0) {
        return Err(InputError::at(cli, "--mass-kg", format!("must be > 0, got {mass_kg}")).into());
    }
    let rho = a
        .air_density_kgpm3
        .or(sc.as_ref().map(|s| s.car.env.air_density_kgpm3))
        .unwrap_or(1.20);
    let g = sc.as_ref().map_or(9.81, |s| s.car.env.gravity_mps2);
    let (wheel_r, rot_kg) = sc.as_ref().map_or((0.25, 0.0), |s| {
        let b = &s.car.body;
        (
            b.wheel_radius_m,
            b.rotating_inertia_kgm2 / (b.wheel_radius_m * b.wheel_radius_m),
        )
    });
    let map = match &a.columns {
        Some(p) => ColumnMap::load(p)?,
        None => ColumnMap::default(),
    };
    let log = read_log_with(&a.log, &map, wheel_r, false)?;
    let track = match (&sc, a.road) {
        (Some(s), _) => s.track.clone(),
        (None, Road::Track) => {
            return Err(InputError::at(cli, "--road", "track needs --scenario").into());
        }
        (None, _) => Track::flat(1.0e7),
    };
    let line = match (&sc, a.road, &a.gps_origin) {
        (Some(s), Road::Track, Some(_)) => Some(super::calibrate::centreline(s)?),
        _ => None,
    };
    let pos = positions(&log, a.road, &track, line.as_ref(), a.gps_origin.as_ref())
        .map_err(super::calibrate::bad_log)?;
    let n = log.len();
    let drive_off: Vec<bool> = (0..n)
        .map(
            |i| match (&log.throttle, log.battery_current_a.is_empty()) {
                (Some(th), _) => th[i] <= 0.0,
                (None, false) => log.battery_current_a[i] < DRIVE_OFF_A,
                (None, true) => true,
            },
        )
        .collect();
    let runs = coast_runs(&log.time_s, &log.speed_mps, &drive_off);
    let xy: Option<Vec<(f64, f64)>> = match (&log.lat_deg, &log.lon_deg) {
        (Some(la), Some(lo)) => {
            let f = GpsFrame {
                lat0_deg: la[0],
                lon0_deg: lo[0],
                rotation_deg: 0.0,
            };
            Some(la.iter().zip(lo).map(|(&x, &y)| f.to_xy(x, y)).collect())
        }
        _ => None,
    };
    let dirs = directions(&runs, xy.as_deref());
    // On a flat road of given grade, the other direction climbs the negative grade.
    let mut elevation = pos.elevation_m.clone();
    if let Road::Flat { sin_grade } = a.road {
        for (&(s, e), &d) in runs.iter().zip(&dirs) {
            for (z, x) in elevation[s..=e].iter_mut().zip(&pos.distance_m[s..=e]) {
                *z = f64::from(d) * sin_grade * x;
            }
        }
    }
    let pts = points(
        &log.time_s,
        &log.speed_mps,
        &pos.distance_m,
        &elevation,
        &runs,
        mass_kg + rot_kg,
        mass_kg * g,
    );
    let mut warnings = Vec::new();
    let by_dir = |d: i8| -> Vec<_> { pts.iter().filter(|p| dirs[p.run] == d).collect() };
    let (plus, minus) = (by_dir(1), by_dir(-1));
    let fits: Vec<(i8, RoadLoadFit)> = [(1i8, &plus), (-1, &minus)]
        .into_iter()
        .filter_map(|(d, p)| fit(p).map(|f| (d, f)))
        .collect();
    let averaged = match fits.as_slice() {
        [(_, a), (_, b)] => RoadLoadFit::average(a, b),
        [(_, one)] => {
            warnings.push(
                "runs in one direction only: a wind or a grade error is not cancelled".to_string(),
            );
            one.clone()
        }
        _ => {
            return Err(InputError::file(
                &a.log,
                format!(
                    "too few coast-down points: {} runs of at least 10 s with the drive off above 2 m/s gave {} points, need 5 in a direction",
                    runs.len(),
                    pts.len()
                ),
            )
            .into());
        }
    };
    let (speed_lo, speed_hi) = pts.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
        (lo.min(p.speed_mps), hi.max(p.speed_mps))
    });
    if speed_hi < 30.0 / 3.6 {
        warnings.push(format!(
            "cda_m2: the runs start at only {:.0} km/h; drag is a small share of the road load",
            speed_hi * 3.6
        ));
    }
    let weight = mass_kg * g;
    let crr = averaged.coefficients[0] / weight;
    let crr_s = averaged.sigma(0) / weight;
    let cda = 2.0 * averaged.coefficients[2] / rho;
    let cda_s = 2.0 * averaged.sigma(2) / rho;
    let z = 1.96;
    let doc = json!({
        "log": a.log.display().to_string(),
        "parameters": {
            "crr": { "value": crr, "sigma": crr_s },
            "cda_m2": { "value": cda, "sigma": cda_s },
        },
        "confidence_95": {
            "crr": [crr - z * crr_s, crr + z * crr_s],
            "cda_m2": [cda - z * cda_s, cda + z * cda_s],
        },
        "road_load": coefficients(&averaged),
        "directions": fits.iter().map(|(d, f)| json!({ "direction": d, "fit": coefficients(f) })).collect::<Vec<_>>(),
        "runs": runs.len(),
        "speed_range_mps": [speed_lo, speed_hi],
        "mass_kg": mass_kg,
        "air_density_kgpm3": rho,
        "warnings": warnings,
    });
    let out = a.out.clone().unwrap_or_else(|| {
        results::default_out_dir("coastdown", sc.as_ref().map_or("log", |s| &s.file.name))
    });
    results::create_dir(&out)?;
    results::write_json(&out.join("calibration.json"), &doc)?;
    println!(
        "coast-down of {} ({} runs, {} points): F(v) = {:.4} + {:.5} v + {:.5} v² N",
        a.log.display(),
        runs.len(),
        averaged.points,
        averaged.coefficients[0],
        averaged.coefficients[1],
        averaged.coefficients[2]
    );
    println!(
        "  crr    {crr:.6} ± {crr_s:.6} (95 %: {:.6}–{:.6})",
        crr - z * crr_s,
        crr + z * crr_s
    );
    println!(
        "  cda_m2 {cda:.5} ± {cda_s:.5} (95 %: {:.5}–{:.5})",
        cda - z * cda_s,
        cda + z * cda_s
    );
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    println!("wrote {}", out.display());
    Ok(())
}
