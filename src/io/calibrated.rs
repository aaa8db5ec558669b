//! `calibrated.toml`: a scenario file rewritten with calibrated values, each annotated with its
//! source logs and σ, its data paths made absolute so that it loads from any folder.

use std::path::Path;

use super::InputError;
use super::Scenario;

/// One value to write: the TOML section and key, the new value, and the comment.
#[derive(Debug, Clone, PartialEq)]
pub struct Edit {
    /// Section, e.g. `vehicle`.
    pub section: &'static str,
    /// Key, e.g. `mass_kg`.
    pub key: &'static str,
    /// The new value as TOML text.
    pub value: String,
    /// The comment after it.
    pub comment: String,
}

/// Keys that hold paths to data tables, by section.
const PATH_KEYS: &[(&str, &str)] = &[
    ("track", "profile_csv"),
    ("track", "corners_csv"),
    ("track.cornering", "racing_line_csv"),
    ("motor", "map_csv"),
    ("battery", "cell_csv"),
    ("driver", "target_table_csv"),
];

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// The scenario's text with `edits` applied (each key replaced in its section, with its old line
/// kept as a comment) and every data path made absolute. Fails if a key is not found.
pub fn rewrite(sc: &Scenario, edits: &[Edit]) -> Result<String, InputError> {
    let dir = sc.path.parent().unwrap_or(Path::new("."));
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut section = String::new();
    let mut out = String::new();
    let mut done = vec![false; edits.len()];
    for line in sc.text.lines() {
        let trimmed = line.trim_start();
        if let Some(t) = table_name(trimmed) {
            section = t;
        }
        let key = entry_key(trimmed);
        if let Some(k) = key {
            if let Some(e) = edits
                .iter()
                .position(|e| e.section == section && e.key == k)
            {
                let ed = &edits[e];
                out.push_str(&format!("# before calibration: {}\n", trimmed));
                out.push_str(&format!("{} = {}   # {}\n", ed.key, ed.value, ed.comment));
                done[e] = true;
                continue;
            }
            if PATH_KEYS.iter().any(|(s, p)| *s == section && *p == k)
                && let Some(rel) = path_value(trimmed)
                && !Path::new(&rel).is_absolute()
            {
                let abs = dir.join(&rel);
                out.push_str(&format!("{k} = {}\n", toml_string(&abs.to_string_lossy())));
                continue;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    if let Some(i) = done.iter().position(|d| !d) {
        return Err(InputError::at(
            &sc.path,
            format!("{}.{}", edits[i].section, edits[i].key),
            "not found in the scenario's text; cannot write the calibrated value",
        ));
    }
    Ok(out)
}

/// The name of the table a `[name]` line opens.
fn table_name(trimmed: &str) -> Option<String> {
    trimmed.starts_with('[').then(|| {
        trimmed
            .trim_start_matches('[')
            .split(']')
            .next()
            .unwrap_or("")
            .trim()
            .to_string()
    })
}

/// The key of a `key = value` line (not a comment).
fn entry_key(trimmed: &str) -> Option<&str> {
    trimmed
        .split('=')
        .next()
        .map(str::trim)
        .filter(|_| trimmed.contains('=') && !trimmed.starts_with('#'))
}

/// The quoted string value of a `key = "value"  # comment` line.
fn path_value(line: &str) -> Option<String> {
    let v = line.split_once('=')?.1.trim();
    let q = v.chars().next()?;
    if q != '"' && q != '\'' {
        return None;
    }
    let rest = &v[1..];
    let end = rest.find(q)?;
    Some(rest[..end].to_string())
}

/// `text` (a scenario file) with `key = value   # comment` set in the table `[section]`: a key
/// already there is replaced (its old line kept as a comment), a missing key is added after the
/// table's last entry, and a missing table is added at the end of the file.
pub fn set_in_table(text: &str, section: &str, entries: &[(&str, String, String)]) -> String {
    let line_of = |(k, v, c): &(&str, String, String)| format!("{k} = {v}   # {c}\n");
    let mut out = String::new();
    let mut current = String::new();
    let mut done = vec![false; entries.len()];
    // Where the table's last entry ends in `out` (new keys go there).
    let mut table_end = None::<usize>;
    for line in text.lines() {
        let trimmed = line.trim_start();
        if let Some(t) = table_name(trimmed) {
            current = t;
        }
        let key = entry_key(trimmed);
        if current == section {
            if let Some(i) = key.and_then(|k| entries.iter().position(|e| e.0 == k)) {
                out.push_str(&format!("# before calibration: {trimmed}\n"));
                out.push_str(&line_of(&entries[i]));
                done[i] = true;
                table_end = Some(out.len());
                continue;
            }
            out.push_str(line);
            out.push('\n');
            if key.is_some() || trimmed.starts_with('[') {
                table_end = Some(out.len());
            }
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    let missing: String = entries
        .iter()
        .zip(&done)
        .filter(|(_, d)| !**d)
        .map(|(e, _)| line_of(e))
        .collect();
    match table_end {
        Some(at) => out.insert_str(at, &missing),
        None if !missing.is_empty() => {
            out.push_str(&format!("\n[{section}]\n"));
            out.push_str(&missing);
        }
        None => {}
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_is_replaced_added_or_given_its_table() {
        let text = "a = 1\n\n[u]\nx = 1   # old\n# note\ny = 2\n\n[v]\nz = 3\n";
        let e = |k: &'static str, v: &str| (k, v.to_string(), "new".to_string());
        let out = set_in_table(text, "u", &[e("x", "5"), e("w", "6")]);
        assert_eq!(
            out,
            "a = 1\n\n[u]\n# before calibration: x = 1   # old\nx = 5   # new\n# note\ny = 2\nw = 6   # new\n\n[v]\nz = 3\n"
        );
        let out = set_in_table("a = 1\n", "u", &[e("x", "5")]);
        assert_eq!(out, "a = 1\n\n[u]\nx = 5   # new\n");
        assert_eq!(set_in_table(text, "u", &[]), text);
    }
}
