//! What a race result tells a team: per-attack figures and the driver's target-speed table.

use crate::model::track::Track;
use crate::sim::race::RaceOutcome;
use crate::sim::{LapRun, Trace};

/// One row of the driver's table: where, what speed to hold, in which gear, at what current.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TargetRow {
    /// Attack, 1-based.
    pub attack: usize,
    /// Distance from the line, m.
    pub distance_m: f64,
    /// Corner name at its apex, empty elsewhere.
    pub corner: String,
    /// Target speed the driver holds there (after the cornering limit), km/h.
    pub target_speed_kmh: f64,
    /// Speed the simulated car has there, km/h.
    pub speed_kmh: f64,
    /// Gear, 1-based.
    pub gear: u32,
    /// Battery current, A (what the ammeter shows).
    pub battery_current_a: f64,
}

/// The trace row at or just after `distance_m`.
fn row_at(trace: &Trace, distance_m: f64) -> usize {
    trace
        .distance_m
        .partition_point(|&d| d < distance_m)
        .min(trace.len().saturating_sub(1))
}

/// One row per `step_m` metres and one per corner apex, for every attack run.
pub fn target_table(track: &Track, runs: &[LapRun], step_m: f64) -> Vec<TargetRow> {
    let mut marks: Vec<(f64, String)> = Vec::new();
    let mut d = 0.0;
    while d < track.length_m {
        marks.push((d, String::new()));
        d += step_m;
    }
    for c in &track.corners {
        marks.push((c.apex_m, format!("T{} {}", c.turn, c.name)));
    }
    marks.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rows = Vec::new();
    for (a, run) in runs.iter().enumerate() {
        let tr = &run.trace;
        if tr.is_empty() {
            continue;
        }
        for (d, corner) in &marks {
            if *d > tr.distance_m[tr.len() - 1] {
                break;
            }
            let i = row_at(tr, *d);
            rows.push(TargetRow {
                attack: a + 1,
                distance_m: *d,
                corner: corner.clone(),
                target_speed_kmh: tr.target_speed_mps[i] * 3.6,
                speed_kmh: tr.speed_mps[i] * 3.6,
                gear: tr.gear[i],
                battery_current_a: tr.battery_current_a[i],
            });
        }
    }
    rows
}

/// Per-attack figures of a race (written into `summary.json`, and read back from it by the card).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RaceFigures {
    /// Sum of the attack times, s.
    pub race_time_s: f64,
    /// Attack times, s.
    pub attack_times_s: Vec<f64>,
    /// Battery energy per attack, W·h.
    pub attack_energy_wh: Vec<f64>,
    /// SOC at the end of each attack.
    pub attack_soc_end: Vec<f64>,
    /// Largest battery current per attack, A.
    pub attack_max_current_a: Vec<f64>,
    /// Largest breaker heat per attack (fraction of trip).
    pub attack_max_breaker_heat: Vec<f64>,
    /// Shifts per attack.
    pub attack_shifts: Vec<u32>,
    /// Breaker trips over the race.
    pub breaker_trips: u32,
    /// Battery energy over the race, W·h.
    pub energy_wh: f64,
    /// True if the race counts.
    pub feasible: bool,
    /// Why it does not, if it does not.
    pub violation: Option<String>,
}

impl RaceFigures {
    /// The figures of an outcome.
    pub fn of(o: &RaceOutcome) -> Self {
        Self {
            race_time_s: o.total_time_s,
            attack_times_s: o.attacks.iter().map(|a| a.lap_time_s).collect(),
            attack_energy_wh: o.attacks.iter().map(|a| a.energy_wh).collect(),
            attack_soc_end: o.attacks.iter().map(|a| a.soc_end).collect(),
            attack_max_current_a: o.attacks.iter().map(|a| a.max_battery_current_a).collect(),
            attack_max_breaker_heat: o.attacks.iter().map(|a| a.max_breaker_heat).collect(),
            attack_shifts: o.attacks.iter().map(|a| a.shifts).collect(),
            breaker_trips: o.attacks.iter().map(|a| a.breaker_trips).sum(),
            energy_wh: o.energy_wh(),
            feasible: o.feasible(),
            violation: o.violation.map(|v| v.to_string()),
        }
    }
}

/// `s` cut and padded to `width` terminal columns (a CJK character takes two).
pub fn pad_columns(s: &str, width: usize) -> String {
    use unicode_width::UnicodeWidthChar;
    let mut out = String::new();
    let mut used = 0;
    for c in s.chars() {
        let w = c.width().unwrap_or(0);
        if used + w > width {
            break;
        }
        out.push(c);
        used += w;
    }
    out.extend(std::iter::repeat_n(' ', width - used));
    out
}

/// The driver's table as text: one line per mark, the attacks side by side.
pub fn format_target_table(rows: &[TargetRow]) -> String {
    let attacks = rows.iter().map(|r| r.attack).max().unwrap_or(0);
    let mut out = String::new();
    out.push_str(&format!("{:>7}  {:<34}", "dist m", "corner"));
    for a in 1..=attacks {
        out.push_str(&format!(" | attack {a}: km/h gear   A"));
    }
    out.push('\n');
    let first: Vec<&TargetRow> = rows.iter().filter(|r| r.attack == 1).collect();
    for (k, r) in first.iter().enumerate() {
        out.push_str(&format!(
            "{:>7.0}  {}",
            r.distance_m,
            pad_columns(&r.corner, 34)
        ));
        for a in 1..=attacks {
            match rows.iter().filter(|x| x.attack == a).nth(k) {
                Some(x) => out.push_str(&format!(
                    " |        {:>5.1} {:>4} {:>4.1}",
                    x.target_speed_kmh, x.gear, x.battery_current_a
                )),
                None => out.push_str(" |                       "),
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::pad_columns;
    use unicode_width::UnicodeWidthStr;

    #[test]
    fn names_pad_to_display_columns() {
        // ヘアピン is four characters and eight columns wide.
        let a = pad_columns("T11 Hairpin (ヘアピン)", 34);
        let b = pad_columns("T10 Turn 10", 34);
        assert_eq!(a.width(), 34);
        assert_eq!(b.width(), 34);
        // Cut on a column count, never inside a wide character.
        assert_eq!(pad_columns("T11 ヘアピン", 8), "T11 ヘア");
        assert_eq!(pad_columns("T11 ヘアピン", 9), "T11 ヘア ");
    }
}
