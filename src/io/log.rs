//! A team's data log: CSV with a header, one row per sample.
//!
//! Required columns: `time_s`, one of `speed_mps` / `speed_kmh` / `wheel_rpm`, and
//! `battery_current_a`. Optional: `battery_voltage_v`, `motor_current_a`, `motor_rpm`, `gear`
//! (1-based), `distance_m`, `lat_deg` with `lon_deg`, `throttle` (0–1) and `altitude_m`. Other
//! columns are ignored. A logger whose header says something else is read through a
//! [`ColumnMap`] (`--columns map.toml`).
//!
//! Every error names the file, the row (its line in the file) and the column: a missing required
//! column, a cell that is empty or not a finite number, an unknown unit, time that does not
//! increase, a gap in time, a log without data.

pub mod columns;

use std::path::Path;

pub use columns::ColumnMap;
use columns::{NAMES, bracket_unit, own_unit, si_factor};

use super::InputError;

pub use crate::model::log::Log;

/// One of our columns found in the file.
struct Found {
    name: &'static str,
    index: usize,
    header: String,
    scale: f64,
    offset: f64,
    si: f64,
}

/// A sample interval more than this many times the median, and longer than [`GAP_MIN_S`], is a
/// gap.
pub const GAP_FACTOR: f64 = 10.0;
/// The shortest interval that counts as a gap, s.
pub const GAP_MIN_S: f64 = 1.0;

/// Reads a log. `wheel_radius_m` turns `wheel_rpm` into a speed.
pub fn read_log(path: &Path, map: &ColumnMap, wheel_radius_m: f64) -> Result<Log, InputError> {
    read_log_with(path, map, wheel_radius_m, true)
}

/// [`read_log`], with the battery current optional unless `require_current` (a coast-down
/// needs none).
pub fn read_log_with(
    path: &Path,
    map: &ColumnMap,
    wheel_radius_m: f64,
    require_current: bool,
) -> Result<Log, InputError> {
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(file);
    let csv_err = |e: csv::Error| match e.position() {
        Some(p) => InputError::at(
            path,
            format!("row {}", p.line()),
            format!("malformed CSV: {e}"),
        ),
        None => InputError::file(path, format!("malformed CSV: {e}")),
    };
    let headers = rdr.headers().map_err(csv_err)?.clone();
    let mut found = Vec::new();
    for &(name, kind) in NAMES {
        let (header, unit, scale, offset) = match map.columns.get(name) {
            Some(spec) => {
                let h = spec.column.trim();
                if !headers.iter().any(|x| x == h) {
                    return Err(InputError::at(
                        path,
                        "header",
                        format!(
                            "the column map names column {h:?} for {name}, which is not in the header (found: {})",
                            headers.iter().collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
                let unit = spec
                    .unit
                    .clone()
                    .or_else(|| bracket_unit(h).map(str::to_string))
                    .unwrap_or_else(|| own_unit(name, kind).to_string());
                (h.to_string(), unit, spec.scale, spec.offset)
            }
            None if headers.iter().any(|x| x == name) => {
                (name.to_string(), own_unit(name, kind).to_string(), 1.0, 0.0)
            }
            None => continue,
        };
        let si = si_factor(kind, &unit).ok_or_else(|| {
            InputError::at(
                path,
                format!("column {header}"),
                format!("unknown unit {unit:?} for {name}"),
            )
        })?;
        let index = headers.iter().position(|x| x == header).unwrap_or(0);
        found.push(Found {
            name,
            index,
            header,
            scale,
            offset,
            si,
        });
    }
    let has = |n: &str| found.iter().any(|f| f.name == n);
    let mut missing = Vec::new();
    if !has("time_s") {
        missing.push("time_s");
    }
    if !(has("speed_mps") || has("speed_kmh") || has("wheel_rpm")) {
        missing.push("one of speed_mps, speed_kmh, wheel_rpm");
    }
    if require_current && !has("battery_current_a") {
        missing.push("battery_current_a");
    }
    if has("lat_deg") != has("lon_deg") {
        missing.push(if has("lat_deg") { "lon_deg" } else { "lat_deg" });
    }
    if !missing.is_empty() {
        return Err(InputError::at(
            path,
            "header",
            format!(
                "missing column {} (found: {}; a --columns map can name a logger's columns)",
                missing.join(", "),
                headers.iter().collect::<Vec<_>>().join(", ")
            ),
        ));
    }

    let mut values: Vec<Vec<f64>> = vec![Vec::new(); found.len()];
    let mut lines = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(csv_err)?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        for (k, f) in found.iter().enumerate() {
            let text = rec.get(f.index).unwrap_or("");
            let at = || format!("row {line}, column {}", f.header);
            let raw: f64 = text.parse().map_err(|_| {
                let what = if text.is_empty() {
                    "empty cell".to_string()
                } else {
                    format!("{text:?} is not a number")
                };
                InputError::at(path, at(), what)
            })?;
            if !raw.is_finite() {
                return Err(InputError::at(
                    path,
                    at(),
                    format!("{text:?} is not a finite number"),
                ));
            }
            values[k].push((raw * f.scale + f.offset) * f.si);
        }
        lines.push(line);
    }
    if lines.len() < 2 {
        return Err(InputError::file(
            path,
            format!(
                "the log is empty: it needs at least 2 data rows, found {}",
                lines.len()
            ),
        ));
    }
    let take = |n: &str| -> Option<(Vec<f64>, String)> {
        found
            .iter()
            .position(|f| f.name == n)
            .map(|k| (values[k].clone(), found[k].header.clone()))
    };
    let (time_s, time_col) = take("time_s").unwrap_or_default();
    check_time(path, &time_s, &lines, &time_col)?;
    let (speed_mps, speed_col) = if let Some(s) = take("speed_mps") {
        s
    } else if let Some(s) = take("speed_kmh") {
        s
    } else {
        let (rpm, col) = take("wheel_rpm").unwrap_or_default();
        let k = wheel_radius_m * std::f64::consts::PI / 30.0;
        (rpm.iter().map(|n| n * k).collect(), col)
    };
    if let Some(i) = speed_mps.iter().position(|&v| v < 0.0) {
        return Err(InputError::at(
            path,
            format!("row {}, column {speed_col}", lines[i]),
            format!("speed {} m/s is negative", speed_mps[i]),
        ));
    }
    let opt = |n: &str| take(n).map(|(v, _)| v);
    if let Some((g, col)) = take("gear")
        && let Some(i) = g.iter().position(|&x| x < 1.0 || x.fract() != 0.0)
    {
        return Err(InputError::at(
            path,
            format!("row {}, column {col}", lines[i]),
            format!("gear {} is not a whole number ≥ 1", g[i]),
        ));
    }
    Ok(Log {
        path: path.to_path_buf(),
        time_s,
        speed_mps,
        battery_current_a: opt("battery_current_a").unwrap_or_default(),
        battery_voltage_v: opt("battery_voltage_v"),
        motor_current_a: opt("motor_current_a"),
        motor_rpm: opt("motor_rpm"),
        gear: opt("gear"),
        distance_m: opt("distance_m"),
        lat_deg: opt("lat_deg"),
        lon_deg: opt("lon_deg"),
        throttle: opt("throttle"),
        altitude_m: opt("altitude_m"),
        lines,
    })
}

/// Time must increase from row to row, without gaps.
fn check_time(path: &Path, t: &[f64], lines: &[u64], column: &str) -> Result<(), InputError> {
    let mut dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if let Some(i) = dts.iter().position(|&d| d <= 0.0) {
        return Err(InputError::at(
            path,
            format!("row {}, column {column}", lines[i + 1]),
            format!(
                "time {} s does not increase (the row before has {} s)",
                t[i + 1],
                t[i]
            ),
        ));
    }
    let raw = dts.clone();
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let gap = (GAP_FACTOR * median).max(GAP_MIN_S);
    if let Some(i) = raw.iter().position(|&d| d > gap) {
        return Err(InputError::at(
            path,
            format!("row {}, column {column}", lines[i + 1]),
            format!(
                "a gap of {:.3} s in time (the log's median interval is {median:.3} s; gaps over {gap:.3} s are not allowed: split the log into two files)",
                raw[i]
            ),
        ));
    }
    Ok(())
}
