//! Reading the data tables a scenario refers to (CSV with a header; `#` starts a comment line).
//!
//! Every error names the file, the row (the line number in the file) and the column.

use std::path::Path;

use super::error::InputError;
use super::results::CsvText;
use crate::model::motor::DcMotor;
use crate::model::profile::Profile;
use crate::model::table::{Table1, Table2, TableError};
use crate::model::track::Corner;

/// Columns of numbers read from a CSV file, with the file line of each row.
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    /// One vector per requested column.
    pub values: Vec<Vec<f64>>,
    /// Line number (1-based) of each row in the file.
    pub lines: Vec<u64>,
}

fn reader(path: &Path) -> Result<csv::Reader<std::fs::File>, InputError> {
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
    Ok(csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(file))
}

fn csv_error(path: &Path, e: csv::Error) -> InputError {
    match e.position() {
        Some(p) => InputError::at(
            path,
            format!("row {}", p.line()),
            format!("malformed CSV: {e}"),
        ),
        None => InputError::file(path, format!("malformed CSV: {e}")),
    }
}

fn parse_number(path: &Path, line: u64, column: &str, text: &str) -> Result<f64, InputError> {
    let v: f64 = text.parse().map_err(|_| {
        InputError::at(
            path,
            format!("row {line}, column {column}"),
            format!("{text:?} is not a number"),
        )
    })?;
    if !v.is_finite() {
        return Err(InputError::at(
            path,
            format!("row {line}, column {column}"),
            format!("{text:?} is not a finite number"),
        ));
    }
    Ok(v)
}

/// Reads the named numeric columns of a CSV file (other columns are ignored).
pub fn read_columns(path: &Path, names: &[&str]) -> Result<Columns, InputError> {
    let mut rdr = reader(path)?;
    let headers = rdr.headers().map_err(|e| csv_error(path, e))?.clone();
    let mut index = Vec::with_capacity(names.len());
    for &n in names {
        let i = headers.iter().position(|h| h == n).ok_or_else(|| {
            InputError::at(
                path,
                "header",
                format!(
                    "missing column {n:?} (found: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        index.push(i);
    }
    let mut values = vec![Vec::new(); names.len()];
    let mut lines = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_error(path, e))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        for (k, &i) in index.iter().enumerate() {
            values[k].push(parse_number(path, line, names[k], &rec[i])?);
        }
        lines.push(line);
    }
    if lines.len() < 2 {
        return Err(InputError::file(
            path,
            format!("needs at least 2 data rows, found {}", lines.len()),
        ));
    }
    Ok(Columns { values, lines })
}

/// Turns a table error into an input error that names the row and column.
pub fn table_error(path: &Path, cols: &Columns, column: &str, e: TableError) -> InputError {
    let row = |i: usize| cols.lines.get(i).copied().unwrap_or(0);
    match e {
        TableError::NotIncreasing {
            index,
            value,
            previous,
            ..
        } => InputError::at(
            path,
            format!("row {}, column {column}", row(index)),
            format!(
                "{value} is not above the row before ({previous}); the column must be strictly increasing"
            ),
        ),
        TableError::NotFinite { index, value, .. } => InputError::at(
            path,
            format!("row {}, column {column}", row(index)),
            format!("{value} is not finite"),
        ),
        other => InputError::at(path, format!("column {column}"), other.to_string()),
    }
}

pub(crate) fn check_each(
    path: &Path,
    cols: &Columns,
    k: usize,
    column: &str,
    ok: impl Fn(f64) -> bool,
    what: &str,
) -> Result<(), InputError> {
    for (i, &v) in cols.values[k].iter().enumerate() {
        if !ok(v) {
            return Err(InputError::at(
                path,
                format!("row {}, column {column}", cols.lines[i]),
                format!("{} {what}", super::ranges::short(v)),
            ));
        }
    }
    Ok(())
}

/// A cell's open-circuit voltage over SOC from columns 0 (`soc`, in [0, 1], increasing) and
/// 1 (`ocv_v`, > 0) of `cols`.
pub(crate) fn ocv_table(path: &Path, cols: &Columns) -> Result<Table1, InputError> {
    check_each(
        path,
        cols,
        0,
        "soc",
        |v| (0.0..=1.0).contains(&v),
        "is outside [0, 1]",
    )?;
    check_each(path, cols, 1, "ocv_v", |v| v > 0.0, "must be > 0")?;
    Table1::new("soc", cols.values[0].clone(), cols.values[1].clone())
        .map_err(|e| table_error(path, cols, "soc", e))
}

/// Cell OCV and resistance tables: columns `soc, ocv_v, r_int_ohm`.
pub fn read_cell_table(path: &Path) -> Result<(Table1, Table1), InputError> {
    let cols = read_columns(path, &["soc", "ocv_v", "r_int_ohm"])?;
    let ocv = ocv_table(path, &cols)?;
    check_each(path, &cols, 2, "r_int_ohm", |v| v >= 0.0, "must be ≥ 0")?;
    let r = Table1::new("soc", cols.values[0].clone(), cols.values[2].clone())
        .map_err(|e| table_error(path, &cols, "soc", e))?;
    Ok((ocv, r))
}

/// Name of the first header cell of a motor map.
pub const MOTOR_MAP_CORNER: &str = "current_a\\speed_rpm";

/// A motor map in wide layout: the header is `current_a\speed_rpm` followed by the motor speeds
/// (rpm, increasing); each row is a motor current (A, increasing) followed by the torques (N·m).
pub fn read_motor_map(path: &Path) -> Result<Table2, InputError> {
    let (map, lines) = read_wide_table(path, "current_a", "speed_rpm")?;
    let currents = map.x_axis().points();
    if let Some(i) = currents.iter().position(|&c| c < 0.0) {
        return Err(InputError::at(
            path,
            format!("row {}, column current_a", lines[i]),
            "must be ≥ 0",
        ));
    }
    Ok(map)
}

/// A table in wide layout: the header is a corner cell followed by the column axis values
/// (increasing); each row is a row axis value (increasing) followed by the cells. Returns the
/// table over (row axis, column axis) and the file line of each row.
pub fn read_wide_table(
    path: &Path,
    row_axis: &'static str,
    column_axis: &'static str,
) -> Result<(Table2, Vec<u64>), InputError> {
    let mut rdr = reader(path)?;
    let headers = rdr.headers().map_err(|e| csv_error(path, e))?.clone();
    if headers.len() < 3 {
        return Err(InputError::at(
            path,
            "header",
            format!("needs a corner cell and at least 2 values of {column_axis}"),
        ));
    }
    let header_line = 1 + comment_lines_before_header(path);
    let mut cols = Vec::new();
    for (j, h) in headers.iter().enumerate().skip(1) {
        cols.push(parse_number(
            path,
            header_line,
            &format!("{} ({column_axis})", j + 1),
            h,
        )?);
    }
    let mut rows = Vec::new();
    let mut values = Vec::new();
    let mut lines = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_error(path, e))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        rows.push(parse_number(path, line, row_axis, &rec[0])?);
        for (j, cell) in rec.iter().enumerate().skip(1) {
            values.push(parse_number(
                path,
                line,
                &format!("{} ({} {column_axis})", j + 1, &headers[j]),
                cell,
            )?);
        }
        lines.push(line);
    }
    if rows.len() < 2 {
        return Err(InputError::file(
            path,
            format!("needs at least 2 {row_axis} rows, found {}", rows.len()),
        ));
    }
    let col_rows = Columns {
        values: vec![cols.clone()],
        lines: vec![header_line; cols.len()],
    };
    if let Err(e) = crate::model::table::Axis::new(column_axis, cols.clone()) {
        return Err(table_error(
            path,
            &col_rows,
            &format!("header {column_axis}"),
            e,
        ));
    }
    let row_cols = Columns {
        values: vec![rows.clone()],
        lines: lines.clone(),
    };
    let table = Table2::new(row_axis, rows, column_axis, cols, values)
        .map_err(|e| table_error(path, &row_cols, row_axis, e))?;
    Ok((table, lines))
}

fn comment_lines_before_header(path: &Path) -> u64 {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .take_while(|l| l.trim_start().starts_with('#'))
                .count() as u64
        })
        .unwrap_or(0)
}

/// Writes a motor map generated from a DC-motor model, with a comment header that documents it.
pub fn motor_map_csv(
    model: &DcMotor,
    currents_a: &[f64],
    speeds_rpm: &[f64],
    provenance: &str,
) -> Result<String, csv::Error> {
    let comments = format!(
        "{provenance}\nGenerated by `evlap motor-map` from T = K_t (I - I_0) - b w with K_t = {} N m/A, I_0 = {} A, b = {} N m s/rad.\nRows: motor current (A). Columns: motor speed (rpm). Cells: shaft torque (N m); negative = friction (the hub freewheels).",
        model.torque_constant_nm_per_a, model.no_load_current_a, model.viscous_friction_nms_per_rad
    );
    wide_table_csv(
        &comments,
        MOTOR_MAP_CORNER,
        currents_a,
        speeds_rpm,
        6,
        |i, n| model.torque_nm(i, n * crate::model::motor::RPM_TO_RAD_PER_S),
    )
}

/// CSV text of a table in the wide layout that [`read_wide_table`] reads: each line of
/// `comments` as a `# ` line, a header of `corner` and the column values, then one line per row
/// value with the cells `cell(row, column)` to `decimals` places.
pub fn wide_table_csv(
    comments: &str,
    corner: &str,
    rows: &[f64],
    columns: &[f64],
    decimals: usize,
    cell: impl Fn(f64, f64) -> f64,
) -> Result<String, csv::Error> {
    let preamble: String = comments.lines().map(|line| format!("# {line}\n")).collect();
    let header = std::iter::once(corner.to_string()).chain(columns.iter().map(|c| c.to_string()));
    let mut out = CsvText::with_preamble(&preamble, header)?;
    for &r in rows {
        let cells = columns
            .iter()
            .map(|&c| format!("{:.*}", decimals, cell(r, c)));
        out.row(std::iter::once(r.to_string()).chain(cells))?;
    }
    out.finish()
}

/// Elevation profile: distance, elevation and centre-line x/y columns.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileData {
    /// Distance from the line, m.
    pub distance_m: Vec<f64>,
    /// Elevation, m.
    pub elevation_m: Vec<f64>,
    /// Centre line x, m.
    pub x_m: Vec<f64>,
    /// Centre line y, m.
    pub y_m: Vec<f64>,
    /// File lines of the rows.
    pub lines: Vec<u64>,
}

/// Reads a track profile with columns `s_m, x_m, y_m` and the named elevation column.
pub fn read_profile(path: &Path, elevation_column: &str) -> Result<ProfileData, InputError> {
    let cols = read_columns(path, &["s_m", "x_m", "y_m", elevation_column])?;
    crate::model::table::Axis::new("s_m", cols.values[0].clone())
        .map_err(|e| table_error(path, &cols, "s_m", e))?;
    if cols.values[0][0] != 0.0 {
        return Err(InputError::at(
            path,
            format!("row {}, column s_m", cols.lines[0]),
            format!(
                "the profile must start at the line (s_m = 0), got {}",
                cols.values[0][0]
            ),
        ));
    }
    let mut v = cols.values;
    Ok(ProfileData {
        elevation_m: v.remove(3),
        y_m: v.remove(2),
        x_m: v.remove(1),
        distance_m: v.remove(0),
        lines: cols.lines,
    })
}

/// Reads a closed polyline `x_m, y_m` (a racing line). The header may be a plain `x_m,y_m` row
/// or, as in the TUMFTM racetrack-database, a comment `# x_m,y_m`; other `#` lines are comments.
pub fn read_polyline(path: &Path) -> Result<(Vec<f64>, Vec<f64>), InputError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let mut header = false;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        let cells: Vec<&str> = line
            .trim_start_matches('#')
            .split(',')
            .map(str::trim)
            .collect();
        if cells.len() >= 2 && cells[0] == "x_m" && cells[1] == "y_m" {
            header = true;
            continue;
        }
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !header {
            return Err(InputError::at(
                path,
                format!("row {}", i + 1),
                "expected a header x_m,y_m (or # x_m,y_m) before the data",
            ));
        }
        if cells.len() < 2 {
            return Err(InputError::at(
                path,
                format!("row {}", i + 1),
                "needs two columns x_m, y_m",
            ));
        }
        let line_no = (i + 1) as u64;
        x.push(parse_number(path, line_no, "x_m", cells[0])?);
        y.push(parse_number(path, line_no, "y_m", cells[1])?);
    }
    if x.len() < 3 {
        return Err(InputError::file(
            path,
            format!("needs at least 3 points, found {}", x.len()),
        ));
    }
    Ok((x, y))
}

/// Reads the corner table: `turn, name, s_start_m, s_apex_m, s_end_m, r_min_m`.
pub fn read_corners(path: &Path) -> Result<Vec<Corner>, InputError> {
    let mut rdr = reader(path)?;
    let headers = rdr.headers().map_err(|e| csv_error(path, e))?.clone();
    let col = |n: &str| {
        headers
            .iter()
            .position(|h| h == n)
            .ok_or_else(|| InputError::at(path, "header", format!("missing column {n:?}")))
    };
    let (it, iname, is, ia, ie, ir) = (
        col("turn")?,
        col("name")?,
        col("s_start_m")?,
        col("s_apex_m")?,
        col("s_end_m")?,
        col("r_min_m")?,
    );
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_error(path, e))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let turn = rec[it].parse::<u32>().map_err(|_| {
            InputError::at(
                path,
                format!("row {line}, column turn"),
                format!("{:?} is not a turn number", &rec[it]),
            )
        })?;
        let c = Corner {
            turn,
            name: rec[iname].to_string(),
            start_m: parse_number(path, line, "s_start_m", &rec[is])?,
            apex_m: parse_number(path, line, "s_apex_m", &rec[ia])?,
            end_m: parse_number(path, line, "s_end_m", &rec[ie])?,
            min_radius_m: parse_number(path, line, "r_min_m", &rec[ir])?,
        };
        if !(c.start_m <= c.apex_m && c.apex_m <= c.end_m) {
            return Err(InputError::at(
                path,
                format!("row {line}"),
                "s_start_m ≤ s_apex_m ≤ s_end_m does not hold",
            ));
        }
        out.push(c);
    }
    Ok(out)
}

/// A target-speed table `distance_m, target_speed_kmh` that must cover `[0, lap_m]`.
pub fn read_target_table(path: &Path, lap_m: f64) -> Result<Profile, InputError> {
    let cols = read_columns(path, &["distance_m", "target_speed_kmh"])?;
    check_each(
        path,
        &cols,
        1,
        "target_speed_kmh",
        |v| v >= 0.0,
        "must be ≥ 0",
    )?;
    let d = &cols.values[0];
    let (first, last) = (d[0], d[d.len() - 1]);
    if first > 1e-6 || last < lap_m - 1e-6 {
        return Err(InputError::at(
            path,
            "column distance_m",
            format!(
                "the table covers {first} m to {last} m but must cover the whole lap, 0 m to {lap_m} m"
            ),
        ));
    }
    let speeds = cols.values[1].iter().map(|k| k / 3.6).collect();
    Profile::from_knots(d.clone(), speeds).map_err(|e| table_error(path, &cols, "distance_m", e))
}
