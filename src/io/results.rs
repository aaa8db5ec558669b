//! Writing results: trace CSV, JSON summaries, result folders. Files are written atomically
//! through [`crate::files`], so that a killed run never leaves a half-written file.

use std::path::{Path, PathBuf};

pub use crate::files::{WriteError, create_dir, write_atomic, write_json};
use crate::sim::Trace;

/// A new folder name under `results/`: `results/<command>-<scenario>-<UTC time>`, with a
/// counter if that exists already.
pub fn default_out_dir(command: &str, scenario_name: &str) -> PathBuf {
    let stamp = utc_stamp(std::time::SystemTime::now());
    let base = format!("{command}-{}-{stamp}", slug(scenario_name));
    let mut dir = Path::new("results").join(&base);
    let mut n = 2;
    while dir.exists() {
        dir = Path::new("results").join(format!("{base}-{n}"));
        n += 1;
    }
    dir
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// `YYYYMMDD-HHMMSS` in UTC.
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Gregorian date from days since 1970-01-01 (H. Hinnant's `civil_from_days` algorithm).
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + if m <= 2 { 1 } else { 0 }, m, d)
}

/// The names of the trace's columns (`trace.csv`'s header), with their units.
pub const TRACE_COLUMNS: [&str; 20] = [
    "time_s",
    "distance_m",
    "speed_mps",
    "target_speed_mps",
    "accel_mps2",
    "elevation_m",
    "grade",
    "gear",
    "motor_speed_rpm",
    "motor_torque_nm",
    "demand_current_a",
    "motor_current_a",
    "battery_current_a",
    "battery_voltage_v",
    "soc",
    "breaker_heat",
    "tractive_force_n",
    "aero_force_n",
    "rolling_force_n",
    "brake_force_n",
];

/// The trace's columns in the order of [`TRACE_COLUMNS`] (the gear as a float).
pub fn trace_columns(trace: &Trace) -> [std::borrow::Cow<'_, [f64]>; 20] {
    use std::borrow::Cow::Borrowed as B;
    [
        B(&trace.time_s[..]),
        B(&trace.distance_m),
        B(&trace.speed_mps),
        B(&trace.target_speed_mps),
        B(&trace.accel_mps2),
        B(&trace.elevation_m),
        B(&trace.grade),
        std::borrow::Cow::Owned(trace.gear.iter().map(|&g| g as f64).collect()),
        B(&trace.motor_speed_rpm),
        B(&trace.motor_torque_nm),
        B(&trace.demand_current_a),
        B(&trace.motor_current_a),
        B(&trace.battery_current_a),
        B(&trace.battery_voltage_v),
        B(&trace.soc),
        B(&trace.breaker_heat),
        B(&trace.tractive_force_n),
        B(&trace.aero_force_n),
        B(&trace.rolling_force_n),
        B(&trace.brake_force_n),
    ]
}

/// The trace as CSV text (columns named with their units).
pub fn trace_csv(trace: &Trace) -> Result<String, csv::Error> {
    let columns = trace_columns(trace);
    let refs: Vec<&[f64]> = columns.iter().map(|c| &c[..]).collect();
    columns_csv(&TRACE_COLUMNS, &refs)
}

/// CSV text from named columns of equal length: a header line, then one row per index.
/// Numbers are printed with `Display`, the shortest text that reads back to the same `f64`.
pub fn columns_csv(names: &[&str], columns: &[&[f64]]) -> Result<String, csv::Error> {
    debug_assert_eq!(names.len(), columns.len());
    let rows = columns.first().map_or(0, |c| c.len());
    let mut out = CsvText::new(names)?;
    for i in 0..rows {
        out.row(columns.iter().map(|col| col[i].to_string()))?;
    }
    out.finish()
}

/// CSV text written with the `csv` crate: records of already formatted fields, each quoted
/// only where RFC 4180 needs it (a comma, a quote or a line break in it), lines ending in `\n`.
/// Every record must have as many fields as the first.
pub struct CsvText(csv::Writer<Vec<u8>>);

impl CsvText {
    /// A text that starts with the header `names`.
    pub fn new<I, T>(names: I) -> Result<Self, csv::Error>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        Self::with_preamble("", names)
    }

    /// A text that starts with `preamble` as it is (e.g. `# ` comment lines), then the header.
    pub fn with_preamble<I, T>(preamble: &str, names: I) -> Result<Self, csv::Error>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        let mut w = csv::WriterBuilder::new()
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(preamble.as_bytes().to_vec());
        w.write_record(names)?;
        Ok(Self(w))
    }

    /// Appends one record.
    pub fn row<I, T>(&mut self, fields: I) -> Result<(), csv::Error>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        self.0.write_record(fields)
    }

    /// The text.
    pub fn finish(self) -> Result<String, csv::Error> {
        let bytes = self
            .0
            .into_inner()
            .map_err(|e| csv::Error::from(e.into_error()))?;
        // Fields made from text are UTF-8 and the writer adds only ASCII: no copy then.
        Ok(String::from_utf8(bytes)
            .unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_text_quotes_only_where_it_must() {
        let mut t = CsvText::with_preamble("# made by a test\n", ["name", "note"]).unwrap();
        t.row(["T1", "plain"]).unwrap();
        t.row(["Degner 1, 2", "say \"hi\""]).unwrap();
        assert_eq!(
            t.finish().unwrap(),
            "# made by a test\nname,note\nT1,plain\n\"Degner 1, 2\",\"say \"\"hi\"\"\"\n"
        );
        let mut t = CsvText::new(["a", "b"]).unwrap();
        assert!(t.row(["1"]).is_err(), "a short record is refused");
    }

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_800), (2026, 12, 13));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }
}
