//! Strategy files (TOML): what `evlap optimise` writes as `best_strategy.toml` and what
//! `evlap simulate --strategy` and `evlap race --strategy` run.
//!
//! ```toml
//! schema_version = 1
//! [shift]
//! up_rpm = [3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0]   # per gear
//! down_rpm = [1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]
//! [[shift.sections]]            # optional: a track section with its own rule
//! start_m = 2750.0
//! end_m = 3000.0
//! up_rpm = 3600.0
//! down_rpm = 1500.0
//! max_gear = 2                  # 1-based: hold gear 2 or lower here
//! [target]                      # target speed by distance (linear between knots)
//! distance_m = [0.0, 2900.0, 5802.9]
//! speed_mps = [14.0, 12.0, 14.0]
//! [current_cap]                 # optional: battery-current cap by distance
//! distance_m = [0.0, 5802.9]
//! battery_current_a = [5.0, 5.0]
//! [[attacks]]                   # optional, one per attack: scales (and own speeds, caps)
//! speed_scale = 1.0
//! cap_scale = 1.0
//! # speed_mps = [...]           # optional: this attack's target speeds at the target knots
//! # battery_current_a = [...]   # optional: this attack's caps at the current_cap knots
//! # [[attacks.sections]]        # optional: this attack's own shift sections (as shift.sections)
//! ```
//!
//! Speeds are in m/s so that a file written by the optimiser reads back to the very same
//! numbers (floats are written in their shortest exact form).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::InputError;
use super::scenario::Checker;
use crate::model::shift::{SectionRule, ShiftSection, ThresholdShift, Thresholds};
use crate::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};

/// The schema version this build reads and writes.
pub const STRATEGY_SCHEMA_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StrategyFile {
    schema_version: u32,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    note: String,
    shift: ShiftFile,
    target: TargetFile,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    current_cap: Option<CapFile>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    attacks: Vec<AttackFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShiftFile {
    up_rpm: Vec<f64>,
    down_rpm: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    sections: Vec<SectionFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SectionFile {
    start_m: f64,
    end_m: f64,
    up_rpm: f64,
    down_rpm: f64,
    max_gear: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetFile {
    distance_m: Vec<f64>,
    speed_mps: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CapFile {
    distance_m: Vec<f64>,
    battery_current_a: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AttackFile {
    #[serde(default = "one")]
    speed_scale: f64,
    #[serde(default = "one")]
    cap_scale: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    speed_mps: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    battery_current_a: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sections: Option<Vec<SectionFile>>,
}

fn one() -> f64 {
    1.0
}

/// The strategy as TOML text, with `note` as a comment line at the top of the file.
pub fn strategy_toml(s: &RaceStrategy, note: &str) -> String {
    let f = StrategyFile {
        schema_version: STRATEGY_SCHEMA_VERSION,
        note: note.to_string(),
        shift: ShiftFile {
            up_rpm: s.shift.base.up_rpm.clone(),
            down_rpm: s.shift.base.down_rpm.clone(),
            sections: section_files(&s.shift.sections),
        },
        target: TargetFile {
            distance_m: s.target.distance_m.clone(),
            speed_mps: s.target.values.clone(),
        },
        current_cap: s.current_cap.as_ref().map(|c| CapFile {
            distance_m: c.distance_m.clone(),
            battery_current_a: c.values.clone(),
        }),
        attacks: s
            .attacks
            .iter()
            .map(|a| AttackFile {
                speed_scale: a.speed_scale,
                cap_scale: a.cap_scale,
                speed_mps: a.target_mps.clone(),
                battery_current_a: a.cap_a.clone(),
                sections: a.sections.as_deref().map(section_files),
            })
            .collect(),
    };
    toml::to_string(&f).expect("a strategy serialises")
}

/// Reads and validates a strategy file for a car with `gears` gears, a lap of `lap_m` and a race
/// of `attacks` attacks (a file without `[[attacks]]` drives every attack alike).
pub fn load_strategy(
    path: &Path,
    gears: usize,
    lap_m: f64,
    attacks: usize,
) -> Result<RaceStrategy, InputError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| InputError::file(path, format!("cannot read: {e}")))?;
    let f: StrategyFile = super::scenario::parse_toml(path, &text)?;
    let err = |field: &str, msg: String| InputError::at(path, field, msg);
    let c = Checker {
        path,
        ranges: super::ranges::STRATEGY,
    };
    if f.schema_version != STRATEGY_SCHEMA_VERSION {
        return Err(err(
            "schema_version",
            format!(
                "this evlap reads version {STRATEGY_SCHEMA_VERSION}, the file is version {}",
                f.schema_version
            ),
        ));
    }
    for (name, v) in [
        ("shift.up_rpm", &f.shift.up_rpm),
        ("shift.down_rpm", &f.shift.down_rpm),
    ] {
        if v.len() != gears {
            return Err(err(
                name,
                format!("needs one value per gear ({gears}), got {}", v.len()),
            ));
        }
        for (i, &x) in v.iter().enumerate() {
            c.positive(&format!("{name}[{i}]"), x)?;
        }
    }
    if let Some(g) = (0..gears).find(|&g| f.shift.down_rpm[g] >= f.shift.up_rpm[g]) {
        return Err(err(
            &format!("shift.down_rpm[{g}]"),
            format!("must be below up_rpm[{g}] ({} rpm)", f.shift.up_rpm[g]),
        ));
    }
    let sections = sections_of(&c, "shift.sections", &f.shift.sections, gears)?;
    let target = knots(
        &c,
        "target",
        &f.target.distance_m,
        "speed_mps",
        &f.target.speed_mps,
        lap_m,
    )?;
    let current_cap = match &f.current_cap {
        None => None,
        Some(cap) => Some(knots(
            &c,
            "current_cap",
            &cap.distance_m,
            "battery_current_a",
            &cap.battery_current_a,
            lap_m,
        )?),
    };
    let plans = if f.attacks.is_empty() {
        vec![AttackPlan::default(); attacks]
    } else if f.attacks.len() != attacks {
        return Err(err(
            "attacks",
            format!(
                "the race has {attacks} attacks, the file plans {}",
                f.attacks.len()
            ),
        ));
    } else {
        let mut plans = Vec::new();
        for (i, a) in f.attacks.iter().enumerate() {
            for (k, v) in [("speed_scale", a.speed_scale), ("cap_scale", a.cap_scale)] {
                c.range(&format!("attacks[{i}].{k}"), v)?;
            }
            if let Some(v) = &a.speed_mps {
                let field = format!("attacks[{i}].speed_mps");
                own_values(&c, &field, v, "target", target.values.len())?;
            }
            if let Some(v) = &a.battery_current_a {
                let field = format!("attacks[{i}].battery_current_a");
                let Some(cap) = &current_cap else {
                    return Err(err(
                        &field,
                        "an attack's own caps need a [current_cap] profile (its knots)".into(),
                    ));
                };
                own_values(&c, &field, v, "current_cap", cap.values.len())?;
            }
            let sections = a
                .sections
                .as_deref()
                .map(|list| sections_of(&c, &format!("attacks[{i}].sections"), list, gears))
                .transpose()?;
            plans.push(AttackPlan {
                speed_scale: a.speed_scale,
                cap_scale: a.cap_scale,
                target_mps: a.speed_mps.clone(),
                cap_a: a.battery_current_a.clone(),
                sections,
            });
        }
        plans
    };
    Ok(RaceStrategy {
        shift: ThresholdShift {
            base: Thresholds {
                up_rpm: f.shift.up_rpm,
                down_rpm: f.shift.down_rpm,
            },
            sections,
        },
        target,
        current_cap,
        attacks: plans,
    })
    .and_then(|s| {
        // Each field is checked above; this is the simulators' own test of the whole plan.
        s.check().map_err(|e| {
            InputError::file(path, format!("not a plan the simulator can drive: {e}"))
        })?;
        Ok(s)
    })
}

fn knots(
    c: &Checker,
    table: &str,
    d: &[f64],
    name: &str,
    v: &[f64],
    lap_m: f64,
) -> Result<KnotProfile, InputError> {
    let err = |field: String, msg: String| InputError::at(c.path, field, msg);
    for (i, &x) in d.iter().enumerate() {
        c.range(&format!("{table}.distance_m[{i}]"), x)?;
    }
    for (i, &x) in v.iter().enumerate() {
        c.range(&format!("{table}.{name}[{i}]"), x)?;
    }
    if d.len() != v.len() || d.is_empty() {
        return Err(err(
            format!("{table}.{name}"),
            format!(
                "needs one value per distance ({}), got {}",
                d.len(),
                v.len()
            ),
        ));
    }
    for i in 1..d.len() {
        if d[i] <= d[i - 1] {
            return Err(err(
                format!("{table}.distance_m[{i}]"),
                format!("{} is not above the knot before ({})", d[i], d[i - 1]),
            ));
        }
    }
    // Knots written from a lap length may round a hair below it: a micrometre is "covered".
    if d.len() > 1 && (d[0] > 1e-6 || d[d.len() - 1] < lap_m - 1e-6) {
        return Err(err(
            format!("{table}.distance_m"),
            format!(
                "the knots cover {} m to {} m but must cover the lap, 0 m to {lap_m} m",
                d[0],
                d[d.len() - 1]
            ),
        ));
    }
    Ok(KnotProfile {
        distance_m: d.to_vec(),
        values: v.to_vec(),
    })
}

/// The shift sections `list` (the table `table`, e.g. `shift.sections`) of a car with `gears`
/// gears, checked.
fn sections_of(
    c: &Checker,
    table: &str,
    list: &[SectionFile],
    gears: usize,
) -> Result<Vec<ShiftSection>, InputError> {
    let err = |field: &str, msg: String| InputError::at(c.path, field, msg);
    let mut sections: Vec<ShiftSection> = Vec::new();
    for (i, s) in list.iter().enumerate() {
        let at = |k: &str| format!("{table}[{i}].{k}");
        for (k, v) in [
            ("start_m", s.start_m),
            ("end_m", s.end_m),
            ("up_rpm", s.up_rpm),
            ("down_rpm", s.down_rpm),
        ] {
            c.range(&at(k), v)?;
        }
        if !(s.end_m > s.start_m && s.start_m >= 0.0) {
            return Err(err(
                &at("end_m"),
                "a section needs 0 ≤ start_m < end_m".into(),
            ));
        }
        if !(s.down_rpm > 0.0 && s.down_rpm < s.up_rpm) {
            return Err(err(&at("down_rpm"), "needs 0 < down_rpm < up_rpm".into()));
        }
        if s.max_gear == 0 || s.max_gear > gears {
            return Err(err(
                &at("max_gear"),
                format!("must be a gear 1..{gears}, got {}", s.max_gear),
            ));
        }
        if sections
            .iter()
            .any(|o| s.start_m < o.end_m && o.start_m < s.end_m)
        {
            return Err(err(
                &format!("{table}[{i}]"),
                "overlaps another section".into(),
            ));
        }
        sections.push(ShiftSection {
            start_m: s.start_m,
            end_m: s.end_m,
            rule: SectionRule {
                up_rpm: s.up_rpm,
                down_rpm: s.down_rpm,
                max_gear: s.max_gear - 1,
            },
        });
    }
    Ok(sections)
}

/// An attack's own values at the `knot` profile's `n` knots (the field `field`), checked: one per
/// knot, each within its range.
fn own_values(
    c: &Checker,
    field: &str,
    values: &[f64],
    knot: &str,
    n: usize,
) -> Result<(), InputError> {
    if values.len() != n {
        return Err(InputError::at(
            c.path,
            field,
            format!(
                "needs one value per {knot} knot ({n}), got {}",
                values.len()
            ),
        ));
    }
    for (j, &x) in values.iter().enumerate() {
        c.range(&format!("{field}[{j}]"), x)?;
    }
    Ok(())
}

/// Sections as the file writes them.
fn section_files(sections: &[ShiftSection]) -> Vec<SectionFile> {
    sections
        .iter()
        .map(|t| SectionFile {
            start_m: t.start_m,
            end_m: t.end_m,
            up_rpm: t.rule.up_rpm,
            down_rpm: t.rule.down_rpm,
            max_gear: t.rule.max_gear + 1,
        })
        .collect()
}
