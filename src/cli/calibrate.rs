//! `evlap calibrate`: fit the car to a team's logs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use evlap::io::calibrated::{Edit, rewrite, set_in_table};
use evlap::io::log::{ColumnMap, Log, read_log};
use evlap::io::{InputError, Scenario, results, tables};
use evlap::opt::calibrate::fit::{Calibration, FitSet, calibrate, replays};
use evlap::opt::calibrate::position::{
    Centreline, GpsFrame, PositionSource, Road, positions, sin_grades,
};
use evlap::opt::calibrate::replay::Replay;
use evlap::opt::calibrate::{LogError, Param, Prepared, Subject, prepare};
use evlap::plot::calibration::ResidualPlot;
use serde::Serialize;
use serde_json::{Map, Value, json};

/// Calibrate a scenario's car from data logs: C_d·A, C_rr, optionally the mass and a drivetrain
/// efficiency factor (force balance along the logs), and the cells' capacity and resistance
/// factor (the pack's voltage), by nonlinear least squares (Levenberg–Marquardt).
///
/// Writes calibration.json (each parameter with its σ, the correlation matrix, warnings),
/// calibrated.toml (the scenario with the fitted values, ready for `evlap optimise`), and per log
/// a residual CSV and picture (logged against replayed speed, current, voltage). The log format
/// and the method: docs/calibration.md.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML): the car to calibrate and its track.
    scenario: PathBuf,
    /// Log files (CSV with a header).
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// Parameters to fit: any of cda, crr, mass, drivetrain, battery (battery = cell capacity and
    /// resistance factor; needs battery_voltage_v).
    #[arg(long, default_value = "cda,crr,battery", value_parser = FitSet::parse)]
    fit: FitSet,
    /// Column map (TOML) for a logger whose columns have other names or units.
    #[arg(long)]
    columns: Option<PathBuf>,
    /// The road: `track` (the scenario's), `flat:GRADE_PCT` (a straight test road) or `altitude`
    /// (grade from the log's altitude_m).
    #[arg(long, default_value = "track", value_parser = parse_road)]
    road: Road,
    /// GPS frame of the track's centre line: LAT,LON,ROTATION_DEG (the origin of the track's x/y
    /// and their rotation from east/north). Suzuka (kv40): 34.8450312,136.5386449,-0.9. Without it
    /// a log's GPS is not used.
    #[arg(long, value_parser = parse_frame)]
    gps_origin: Option<GpsFrame>,
    /// Length of a force-balance window, s.
    #[arg(long, default_value_t = 20.0)]
    window_s: f64,
    /// Replace the scenario's `[uncertainty]` spread of each fitted parameter in calibrated.toml
    /// by the calibration's: a normal about the fitted value with its σ, truncated to the
    /// parameter's physical range (C_d·A, C_rr, mass; the cells' capacity and resistance as
    /// relative σ on `cell_capacity_scale` / `cell_resistance_scale`). Parameters not fitted keep
    /// the scenario's spread.
    #[arg(long)]
    uncertainty: bool,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    plots: super::common::PlotArgs,
}

/// Parses `track`, `flat:PCT` or `altitude`.
pub fn parse_road(s: &str) -> Result<Road, String> {
    match s {
        "track" => Ok(Road::Track),
        "altitude" => Ok(Road::Altitude),
        "flat" => Ok(Road::Flat { sin_grade: 0.0 }),
        _ => match s.strip_prefix("flat:").map(str::parse::<f64>) {
            Some(Ok(p)) if p.is_finite() && p.abs() < 30.0 => Ok(Road::Flat {
                sin_grade: (p / 100.0).atan().sin(),
            }),
            _ => Err(format!(
                "{s:?}: expected track, altitude, flat or flat:GRADE_PCT (e.g. flat:0.5)"
            )),
        },
    }
}

pub fn parse_frame(s: &str) -> Result<GpsFrame, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    match v.as_slice() {
        [lat, lon, rot] if lat.abs() <= 90.0 && lon.abs() <= 180.0 => Ok(GpsFrame {
            lat0_deg: *lat,
            lon0_deg: *lon,
            rotation_deg: *rot,
        }),
        [lat, lon] if lat.abs() <= 90.0 && lon.abs() <= 180.0 => Ok(GpsFrame {
            lat0_deg: *lat,
            lon0_deg: *lon,
            rotation_deg: 0.0,
        }),
        _ => Err(format!("{s:?}: expected LAT,LON[,ROTATION_DEG]")),
    }
}

/// What the calibration needs of the scenario: its car, track, shift thresholds and initial SOC.
pub fn subject(sc: &Scenario) -> Subject<'_> {
    Subject {
        car: &sc.car,
        track: &sc.track,
        shift: &sc.strategy.shift,
        initial_soc: sc.start.soc,
    }
}

/// A log the calibration cannot use, as bad input (exit 2).
pub fn bad_log(e: LogError) -> InputError {
    match e.location {
        Some(l) => InputError::at(&e.path, l, e.message),
        None => InputError::file(&e.path, e.message),
    }
}

/// The scenario's centre line (its profile's x/y).
pub fn centreline(sc: &Scenario) -> Result<Centreline, InputError> {
    let dir = sc.path.parent().unwrap_or(Path::new("."));
    let path = dir.join(&sc.file.track.profile_csv);
    let p = tables::read_profile(&path, &sc.file.track.elevation_column)?;
    Ok(Centreline {
        s_m: p.distance_m,
        x_m: p.x_m,
        y_m: p.y_m,
        length_m: sc.track.length_m,
    })
}

/// Reads and prepares the logs.
pub fn load_logs(
    sc: &Scenario,
    paths: &[PathBuf],
    map: &ColumnMap,
    road: Road,
    frame: Option<&GpsFrame>,
    notes: &mut Vec<String>,
) -> anyhow::Result<Vec<Prepared>> {
    let line = match (road, frame) {
        (Road::Track, Some(_)) => Some(centreline(sc)?),
        _ => None,
    };
    let mut out = Vec::new();
    for p in paths {
        let log: Log = read_log(p, map, sc.car.body.wheel_radius_m)?;
        let pos = positions(&log, road, &sc.track, line.as_ref(), frame).map_err(bad_log)?;
        if log.lat_deg.is_some() && pos.source != PositionSource::Gps && road == Road::Track {
            notes.push(format!(
                "{}: has GPS, but without --gps-origin the positions come from the {}",
                log.name(),
                if log.distance_m.is_some() {
                    "log's distance_m"
                } else {
                    "integrated speed"
                }
            ));
        }
        let sin = sin_grades(road, &sc.track, &pos);
        out.push(prepare(&subject(sc), log, pos, sin));
    }
    Ok(out)
}

#[derive(Serialize)]
struct LogReport {
    file: String,
    samples: usize,
    duration_s: f64,
    position_source: PositionSource,
    gps_rms_m: Option<f64>,
    battery_current_offset_a: f64,
    motor_current_offset_a: f64,
    lap_times_s: Vec<f64>,
    replay_lap_times_s: Vec<f64>,
    energy_wh: f64,
    replay_energy_wh: f64,
}

fn fmt(v: f64) -> String {
    format!("{}", (v * 1e6).round() / 1e6)
}

/// The scenario edits for the calibrated values.
fn edits(sc: &Scenario, cal: &Calibration, sources: &str, cell_csv: Option<&Path>) -> Vec<Edit> {
    let mut out = Vec::new();
    let sigma = |p: Param| {
        cal.fitted
            .iter()
            .find(|(q, _)| *q == p)
            .map(|(_, e)| e.sigma)
    };
    let note = |p: Param, unit: &str| {
        format!(
            "CALIBRATED from {sources}: σ {}{unit}",
            sigma(p).map(|s| format!("{:.3e}", s)).unwrap_or_default()
        )
    };
    let v = &cal.values;
    if let Some(_s) = sigma(Param::Cda) {
        let area = sc.file.vehicle.frontal_area_m2;
        out.push(Edit {
            section: "vehicle",
            key: "drag_coefficient",
            value: fmt(v.cda_m2 / area),
            comment: format!(
                "{} (C_d·A {} m2 on the frontal area {area} m2)",
                note(Param::Cda, " m2 in C_d·A"),
                fmt(v.cda_m2)
            ),
        });
    }
    if sigma(Param::Crr).is_some() {
        out.push(Edit {
            section: "vehicle",
            key: "rolling_resistance",
            value: fmt(v.crr),
            comment: note(Param::Crr, ""),
        });
    }
    if sigma(Param::Mass).is_some() {
        out.push(Edit {
            section: "vehicle",
            key: "mass_kg",
            value: fmt(v.mass_kg),
            comment: note(Param::Mass, " kg"),
        });
    }
    if sigma(Param::Drivetrain).is_some() {
        out.push(Edit {
            section: "drivetrain",
            key: "chain_efficiency",
            value: fmt(sc.file.drivetrain.chain_efficiency * v.drivetrain_factor),
            comment: format!(
                "{} (drivetrain factor {} on the chain)",
                note(Param::Drivetrain, ""),
                fmt(v.drivetrain_factor)
            ),
        });
    }
    if sigma(Param::Capacity).is_some() {
        out.push(Edit {
            section: "battery",
            key: "cell_capacity_ah",
            value: fmt(v.cell_capacity_ah),
            comment: note(Param::Capacity, " Ah"),
        });
    }
    if let (Some(_), Some(path)) = (sigma(Param::Resistance), cell_csv) {
        out.push(Edit {
            section: "battery",
            key: "cell_csv",
            value: toml::Value::String(path.to_string_lossy().into_owned()).to_string(),
            comment: format!(
                "the scenario's cell table with r_int_ohm × {} ({})",
                fmt(v.cell_resistance_factor),
                note(Param::Resistance, "")
            ),
        });
    }
    out
}

/// The `[uncertainty]` key that carries a calibrated parameter's spread, and the σ in that key's
/// terms (the capacity and resistance keys are factors about the calibrated cell: relative σ).
/// The drivetrain factor has no key.
fn uncertainty_key(p: Param) -> Option<evlap::model::uncertainty::Param> {
    use evlap::model::uncertainty::Param as U;
    match p {
        Param::Cda => Some(U::DragAreaM2),
        Param::Crr => Some(U::RollingResistance),
        Param::Mass => Some(U::MassKg),
        Param::Capacity => Some(U::CellCapacityScale),
        Param::Resistance => Some(U::CellResistanceScale),
        Param::Drivetrain => None,
    }
}

/// The `[uncertainty]` entries for calibrated.toml: with `all` (`--uncertainty`), every fitted
/// parameter's spread becomes a normal with the calibration's σ, truncated to the physical range;
/// without it, only those whose fitted value falls outside the scenario's own truncation (where
/// the old spread would not load about the new value), each with a note.
fn uncertainty_entries(
    sc: &Scenario,
    cal: &Calibration,
    sources: &str,
    all: bool,
) -> (Vec<(&'static str, String, String)>, Vec<String>) {
    let (mut entries, mut notes) = (Vec::new(), Vec::new());
    let spec = sc.file.uncertainty.as_ref();
    for (p, e) in &cal.fitted {
        let Some(u) = uncertainty_key(*p) else {
            continue;
        };
        let relative = matches!(p, Param::Capacity | Param::Resistance);
        let sd = if relative {
            e.sigma / e.value.abs()
        } else {
            e.sigma
        };
        let old = spec.and_then(|s| s.get(u));
        // A normal or triangular centred by default on the nominal value moves with it.
        let (lo, hi) = u.physical_range();
        let stranded = !relative
            && old.is_some_and(|d| {
                d.dist != "uniform"
                    && d.mean.or(d.mode).is_none()
                    && !(d.min.unwrap_or(lo)..=d.max.unwrap_or(hi)).contains(&e.value)
            });
        if !(all || stranded) || !sd.is_finite() {
            continue;
        }
        if stranded && !all {
            notes.push(format!(
                "uncertainty.{}: the fitted {} {} lies outside the scenario's spread; calibrated.toml carries the calibration's σ for it instead (--uncertainty does this for every fitted parameter)",
                u.key(),
                p.name(),
                fmt(e.value)
            ));
        }
        let was = old.map_or("none".to_string(), |d| {
            toml::to_string(d)
                .map(|t| t.trim().replace('\n', ", "))
                .unwrap_or_default()
        });
        entries.push((
            u.key(),
            format!("{{ dist = \"normal\", sd = {:.3e} }}", sd),
            format!(
                "CALIBRATED from {sources}: {} σ{} about the fitted value, truncated to the physical range [{lo}, {hi}] (scenario's spread: {was})",
                p.name(),
                if relative { " (relative)" } else { "" },
            ),
        ));
    }
    (entries, notes)
}

/// The scenario's cell table with its resistance scaled, as CSV.
fn scaled_cell_csv(sc: &Scenario, factor: f64, sources: &str) -> Result<String, csv::Error> {
    let b = &sc.car.battery;
    let preamble = format!(
        "# {}'s cell table with r_int_ohm multiplied by {factor} (evlap calibrate, from {sources})\n",
        sc.file.name
    );
    let mut s = results::CsvText::with_preamble(&preamble, ["soc", "ocv_v", "r_int_ohm"])?;
    for (i, soc) in b.cell_ocv_v.axis().points().iter().enumerate() {
        s.row([
            soc.to_string(),
            b.cell_ocv_v.values()[i].to_string(),
            (b.cell_resistance_ohm.values()[i] * factor).to_string(),
        ])?;
    }
    s.finish()
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let sc = Scenario::load(&a.scenario)?;
    if !(a.window_s.is_finite() && a.window_s > 0.0) {
        return Err(InputError::at(
            Path::new("command line"),
            "--window-s",
            format!("must be > 0, got {}", a.window_s),
        )
        .into());
    }
    let map = match &a.columns {
        Some(p) => ColumnMap::load(p)?,
        None => ColumnMap::default(),
    };
    let mut notes = Vec::new();
    let logs = load_logs(
        &sc,
        &a.logs,
        &map,
        a.road,
        a.gps_origin.as_ref(),
        &mut notes,
    )?;
    let cal = calibrate(&subject(&sc), &logs, a.fit, a.window_s).map_err(bad_log)?;
    let reps = replays(&subject(&sc), &logs, &cal.values);
    results::create_dir(&a.out)?;
    let sources: Vec<String> = logs.iter().map(|p| p.log.name()).collect();
    let sources = sources.join(", ");

    // calibrated.toml (and its cell table).
    let mut cell_csv = None;
    if cal.fitted.iter().any(|(p, _)| *p == Param::Resistance) {
        let path = std::fs::canonicalize(&a.out)
            .unwrap_or_else(|_| a.out.clone())
            .join("cell_calibrated.csv");
        results::write_atomic(
            &path,
            scaled_cell_csv(&sc, cal.values.cell_resistance_factor, &sources)?.as_bytes(),
        )?;
        cell_csv = Some(path);
    }
    let text = rewrite(&sc, &edits(&sc, &cal, &sources, cell_csv.as_deref()))?;
    let text = text.replacen(
        &format!("name = {}", toml::Value::String(sc.file.name.clone())),
        &format!(
            "name = {}   # calibrated by evlap calibrate from {sources}",
            toml::Value::String(format!("{}-calibrated", sc.file.name))
        ),
        1,
    );
    let (entries, replaced) = uncertainty_entries(&sc, &cal, &sources, a.uncertainty);
    notes.extend(replaced);
    let text = set_in_table(&text, "uncertainty", &entries);
    let toml_path = a.out.join("calibrated.toml");
    results::write_atomic(&toml_path, text.as_bytes())?;
    Scenario::load(&toml_path).context("the calibrated scenario does not load (a bug)")?;

    // Residuals.
    let mut log_reports = Vec::new();
    for (p, r) in logs.iter().zip(&reps) {
        let stem = p
            .log
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "log".into());
        write_residuals(&a, &sc, &stem, p, r)?;
        log_reports.push(LogReport {
            file: p.log.path.display().to_string(),
            samples: p.log.len(),
            duration_s: p.log.time_s.last().unwrap_or(&0.0) - p.log.time_s[0],
            position_source: p.pos.source,
            gps_rms_m: p.pos.gps_rms_m,
            battery_current_offset_a: p.battery_offset_a,
            motor_current_offset_a: p.motor_offset_a,
            lap_times_s: r.log_lap_times_s.clone(),
            replay_lap_times_s: r.lap_times_s.clone(),
            energy_wh: r.log_energy_wh,
            replay_energy_wh: r.energy_wh,
        });
    }

    let mut params = Map::new();
    for (p, e) in &cal.fitted {
        params.insert(p.name().into(), json!(e));
    }
    let mut fixed = Map::new();
    for p in [
        Param::Cda,
        Param::Crr,
        Param::Mass,
        Param::Drivetrain,
        Param::Capacity,
        Param::Resistance,
    ] {
        if !cal.fitted.iter().any(|(q, _)| *q == p) {
            fixed.insert(p.name().into(), json!(cal.values.get(p)));
        }
    }
    let names: Vec<&str> = cal.fitted.iter().map(|(p, _)| p.name()).collect();
    let fit_json = |o: &Option<evlap::opt::calibrate::FitOutcome>, unit: &str| -> Value {
        o.as_ref().map_or(Value::Null, |o| {
            json!({ "rows": o.rows, format!("rms_{unit}"): o.rms, "evaluations": o.evaluations, "termination": o.termination })
        })
    };
    let wall = started.elapsed().as_secs_f64();
    let doc = json!({
        "scenario": sc.file.name,
        "parameters": params,
        "correlation": { "names": names, "matrix": cal.correlation },
        "fixed": fixed,
        "warnings": cal.warnings,
        "notes": notes,
        "logs": log_reports,
        "fit": {
            "solver": "Levenberg-Marquardt (levenberg-marquardt 0.15, MINPACK's lmder on nalgebra)",
            "window_s": a.window_s,
            "windows": cal.windows,
            "force_balance": fit_json(&cal.road, "n"),
            "pack": fit_json(&cal.pack, "v"),
        },
        "wall_time_s": wall,
    });
    results::write_json(&a.out.join("calibration.json"), &doc)?;

    println!("calibrated {} on {sources} in {wall:.2} s:", sc.file.name);
    for (p, e) in &cal.fitted {
        println!("  {:<30} {:>12.6} ± {:.6}", p.name(), e.value, e.sigma);
    }
    for (l, r) in log_reports.iter().zip(&reps) {
        let _ = r;
        println!(
            "  replay of {}: laps {:?} s (log {:?} s); energy {:.2} W·h (log {:.2} W·h)",
            l.file,
            round1(&l.replay_lap_times_s),
            round1(&l.lap_times_s),
            l.replay_energy_wh,
            l.energy_wh
        );
    }
    for w in cal.warnings.iter().chain(&notes) {
        eprintln!("warning: {w}");
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

fn round1(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 10.0).round() / 10.0).collect()
}

fn write_residuals(
    a: &Args,
    sc: &Scenario,
    stem: &str,
    p: &Prepared,
    r: &Replay,
) -> anyhow::Result<()> {
    let kmh = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x * 3.6).collect() };
    let (logged, replayed) = (kmh(&p.log.speed_mps), kmh(&r.speed_mps));
    // A log without a voltage has no logged-voltage column (never a column of NaN).
    let mut names = vec![
        "time_s",
        "distance_m",
        "speed_kmh",
        "replay_speed_kmh",
        "battery_current_a",
        "replay_battery_current_a",
    ];
    let mut columns: Vec<&[f64]> = vec![
        &p.log.time_s,
        &p.pos.distance_m,
        &logged,
        &replayed,
        &p.battery_current_a,
        &r.battery_current_a,
    ];
    if let Some(v) = &p.log.battery_voltage_v {
        names.push("battery_voltage_v");
        columns.push(v);
    }
    names.push("replay_battery_voltage_v");
    columns.push(&r.battery_voltage_v);
    let csv = results::columns_csv(&names, &columns)?;
    let path = a.out.join(format!("residuals_{stem}.csv"));
    results::write_atomic(&path, csv.as_bytes())?;
    if let Some(format) = a.plots.format() {
        let fig = ResidualPlot {
            title: format!(
                "{} calibrated on {}: logged and replayed",
                sc.file.name,
                p.log.name()
            ),
            time_s: &p.log.time_s,
            speed_kmh: (&logged, &replayed),
            current_a: (&p.battery_current_a, &r.battery_current_a),
            voltage_v: (p.log.battery_voltage_v.as_deref(), &r.battery_voltage_v),
        };
        evlap::plot::save(&fig, &evlap::plot::picture_path(&path, format))?;
    }
    Ok(())
}
