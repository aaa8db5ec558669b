//! The robust figures on the driver's card: the printed plan's chance of counting on the
//! scenario's uncertain car (from `optimise --robust`, assessed out of sample), and what the
//! driver should watch, from the plan's strongest failure drivers placed on its simulated race.

use crate::model::track::Track;
use crate::sim::LapRun;

use super::actions::place;

/// The out-of-sample figures of a plan, as `summary.json`'s `robust` table keeps them.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlanOdds {
    /// Which plan (`best_strategy.toml`, `robust_strategy.toml`).
    pub plan: String,
    /// Share of the fresh cars on which the plan's race counts.
    pub p_count: f64,
    /// Its Wilson 95 % interval.
    pub p_count_ci: [f64; 2],
    /// The race time on the nominal car, s.
    pub nominal_time_s: f64,
}

/// What the card is given: the printed plan's odds and failure drivers, and the other plan's
/// odds.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustInput {
    /// The printed plan.
    pub plan: PlanOdds,
    /// Its failure drivers, strongest first, as assess phrases them (`parameter low: …`).
    pub drivers: Vec<String>,
    /// The other plan of the folder, if any.
    pub other: Option<PlanOdds>,
    /// Fresh cars each plan was assessed on.
    pub cars: usize,
    /// The share of races the robust search required to count.
    pub finish_prob: f64,
}

/// What the card shows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RobustNote {
    /// The printed plan.
    pub plan: PlanOdds,
    /// The other plan of the folder, if any.
    pub other: Option<PlanOdds>,
    /// Fresh cars each plan was assessed on.
    pub cars: usize,
    /// The share of races the robust search required to count.
    pub finish_prob: f64,
    /// What to watch, in the driver's terms (at most [`WATCH_SHOWN`]).
    pub watch: Vec<String>,
}

/// Failure drivers the card turns into things to watch.
pub const WATCH_SHOWN: usize = 2;

/// A parameter of the uncertainty model in words, as the way it fails the plan.
fn in_words(parameter: &str, fails_when: &str) -> String {
    match (parameter, fails_when) {
        ("breaker_ultimate_trip_multiple", "low") => "weak breakers (a low trip multiple)".into(),
        ("ambient_temperature_c", "high") => "a hot afternoon (the breaker trips earlier)".into(),
        ("cell_capacity_scale", "low") => "low-capacity cells".into(),
        ("cell_resistance_scale", "high") => "high-resistance cells".into(),
        ("initial_soc", "low") => "a pack not fully charged".into(),
        ("driver_speed_offset", "high") => "driving faster than the plan".into(),
        (p, w) => format!("a {w} {}", p.replace('_', " ")),
    }
}

/// What a parameter's failures show on the car: the breaker heat, or the SOC.
enum Gauge {
    Breaker,
    Soc,
}

fn gauge(parameter: &str) -> Gauge {
    if parameter.starts_with("breaker_") || parameter == "ambient_temperature_c" {
        Gauge::Breaker
    } else {
        Gauge::Soc
    }
}

/// The things to watch: for each of the strongest drivers, the gauge its failures show on and
/// where the plan's simulated race brings that gauge closest to its limit (the breaker's
/// highest heat: attack and place; the SOC: the lowest end of an attack), then why (two
/// drivers on one gauge share its line).
pub fn watch(drivers: &[String], runs: &[LapRun], track: &Track) -> Vec<String> {
    let mut lines: Vec<(String, Vec<String>)> = Vec::new();
    for d in drivers.iter().take(WATCH_SHOWN) {
        // "parameter low: detail"
        let (head, detail) = d.split_once(": ").unwrap_or((d.as_str(), ""));
        let (parameter, fails_when) = head.rsplit_once(' ').unwrap_or((head, ""));
        let why = in_words(parameter, fails_when);
        let what = match gauge(parameter) {
            Gauge::Breaker => runs
                .iter()
                .enumerate()
                .filter_map(|(a, r)| {
                    let tr = &r.trace;
                    let (i, h) = tr
                        .breaker_heat
                        .iter()
                        .copied()
                        .enumerate()
                        .max_by(|x, y| x.1.total_cmp(&y.1))?;
                    Some((a, tr.distance_m[i], h))
                })
                .max_by(|x, y| x.2.total_cmp(&y.2))
                .map(|(a, m, h)| {
                    format!(
                        "watch the breaker heat in attack {} at {:.0} m ({}): the plan takes it to {:.0} % of a trip",
                        a + 1,
                        m,
                        place(&track.corners, track.length_m, m),
                        100.0 * h
                    )
                }),
            Gauge::Soc => runs
                .iter()
                .enumerate()
                .map(|(a, r)| (a, r.summary.soc_end))
                .min_by(|x, y| x.1.total_cmp(&y.1))
                .map(|(a, s)| {
                    format!(
                        "watch the SOC at the end of attack {}: the plan ends it at {s:.3}",
                        a + 1
                    )
                }),
        };
        let Some(what) = what else { continue };
        let detail = if detail.is_empty() {
            String::new()
        } else {
            format!(" ({detail})")
        };
        // Two drivers on one gauge are one line.
        match lines.iter_mut().find(|(w, _)| *w == what) {
            Some((_, reasons)) => reasons.push(format!("{why}{detail}")),
            None => lines.push((what, vec![format!("{why}{detail}")])),
        }
    }
    lines
        .into_iter()
        .map(|(what, reasons)| format!("{what}; the plan fails on {}", reasons.join(" and on ")))
        .collect()
}

/// The robust block of a page: the plan's odds with their interval, the other plan's, and
/// what to watch.
pub fn robust_html(r: &RobustNote) -> String {
    let odds = |p: &PlanOdds| {
        format!(
            "P(count) <b>{:.3}</b> (95 % interval {:.3}–{:.3})",
            p.p_count, p.p_count_ci[0], p.p_count_ci[1]
        )
    };
    let mut h = format!(
        "<div class=\"robust\"><p><b>On {} sampled cars</b> (the scenario's uncertainty, out of sample): this plan ({}) {}",
        r.cars,
        super::card::esc(&r.plan.plan),
        odds(&r.plan)
    );
    if let Some(o) = &r.other {
        h.push_str(&format!(
            "; {} {}, nominal race {} ({:.1} s)",
            super::card::esc(&o.plan),
            odds(o),
            super::format::mmss(o.nominal_time_s),
            o.nominal_time_s
        ));
    }
    h.push_str(&format!(
        ". The robust search asked for {:.0} %.</p>\n",
        100.0 * r.finish_prob
    ));
    if !r.watch.is_empty() {
        h.push_str("<ul class=\"watch\">\n");
        for w in &r.watch {
            h.push_str(&format!("<li>{}</li>\n", super::card::esc(w)));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</div>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_read_as_the_way_they_fail_the_plan() {
        assert_eq!(
            in_words("breaker_ultimate_trip_multiple", "low"),
            "weak breakers (a low trip multiple)"
        );
        assert_eq!(in_words("mass_kg", "high"), "a high mass kg");
        assert!(matches!(
            gauge("breaker_fast_time_constant_s"),
            Gauge::Breaker
        ));
        assert!(matches!(gauge("cell_capacity_scale"), Gauge::Soc));
    }
}
