//! The driver's card: one printable A4 page per attack (HTML with an embedded SVG) for the
//! cockpit, built from the simulated race.
//!
//! Each attack's page lists what the driver does, stretch by stretch, as the simulation drove
//! it ([`super::actions`]): hold a speed, hold the current at an ammeter figure, coast, brake to
//! a speed, shift. The speed on a row is the car's, never an optimiser target it does not
//! reach. Where holding a speed 1 km/h too low or too high over a stretch changes the lap time
//! by at least [`TOLERANCE_SHOWN_S`], the row says so (measured by re-simulating the attack,
//! [`crate::opt::tolerance`]). Below, the **recovery rules** for this attack: if the SOC at the
//! end of an earlier attack is behind the plan, what to do differently here, in the same terms,
//! found by re-optimising the attacks left from that state ([`crate::opt::recovery`]) and
//! simulating the result.

use super::actions::{ActionRow, Change, actions, changes};
use super::robust::{RobustInput, RobustNote, robust_html, watch};
use crate::io::Scenario;
use crate::opt::recovery::{MarkerRecovery, RecoverySettings, recovery_rules};
use crate::opt::tolerance::{Stretch, Tolerance, tolerances};
use crate::plot::lap::CardStrip;
use crate::plot::{PlotError, svg_string};
use crate::report::format::mmss;
use crate::sim::batch::BatchError;
use crate::sim::plan::RaceStrategy;
use crate::sim::race::{RaceRules, run_race};
use crate::sim::resume::{Carried, next_start, run_race_from};
use crate::sim::{LapStatus, LapSummary};

/// Smallest lap-time change of a tolerance band the card prints, s.
pub const TOLERANCE_SHOWN_S: f64 = 0.1;
/// Changes of a recovery rule the card prints, longest first (the rest are counted).
pub const CHANGES_SHOWN: usize = 2;

/// What the card shows and how hard it works for it.
#[derive(Debug, Clone, PartialEq)]
pub struct CardSettings {
    /// The speed error of the tolerance bands, m/s.
    pub delta_mps: f64,
    /// The recovery search.
    pub recovery: RecoverySettings,
    /// The plan's odds on the uncertain car, if the folder has them (`optimise --robust`).
    pub robust: Option<RobustInput>,
}

impl Default for CardSettings {
    fn default() -> Self {
        Self {
            delta_mps: 1.0 / 3.6,
            recovery: RecoverySettings::default(),
            robust: None,
        }
    }
}

/// Why a card could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CardError {
    /// The plan's profiles cannot be batched.
    #[error("the plan cannot be simulated in batch: {0}")]
    Batch(#[from] BatchError),
    /// The strip could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The plan does not fit the race.
    #[error("{0}")]
    Plan(String),
}

/// One row of an attack's list.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CardRow {
    /// The action and where.
    #[serde(flatten)]
    pub row: ActionRow,
    /// For a held speed: the lap-time change of holding it lower / higher over the stretch.
    pub tolerance: Option<Tolerance>,
}

/// What to do differently in one attack after a SOC deficit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecoveryRule {
    /// The attack the deficit is found after, 1-based.
    pub after_attack: usize,
    /// SOC below the plan there.
    pub soc_deficit: f64,
    /// SOC there.
    pub soc_start: f64,
    /// The changes in this attack against its plan, longest first.
    pub changes: Vec<Change>,
    /// The changes in words.
    pub words: Vec<String>,
    /// Time of the attacks left with the rule, against the plan's, s.
    pub rule_cost_s: f64,
    /// True if the race counts with the rule.
    pub rule_counts: bool,
    /// Time of the attacks left holding the plan from that state, against the plan's, s.
    pub hold_cost_s: f64,
    /// True if the race counts holding the plan.
    pub hold_counts: bool,
    /// Why not, if not.
    pub hold_violation: Option<String>,
}

/// The page of one attack.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AttackCard {
    /// The attack, 1-based.
    pub attack: usize,
    /// Its summary on the plan.
    pub summary: LapSummary,
    /// What to do, by distance.
    pub rows: Vec<CardRow>,
    /// The recovery rules of this attack.
    pub recovery: Vec<RecoveryRule>,
    /// The strip (SVG text).
    #[serde(skip)]
    pub strip_svg: String,
}

/// Everything on the card.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DriverCard {
    /// Scenario name.
    pub scenario: String,
    /// Where the plan comes from (the strategy file's note or path).
    pub source: String,
    /// The result folder (set by the caller).
    pub result_dir: String,
    /// The date the card was made, YYYY-MM-DD (set by the caller).
    pub date: String,
    /// The plan's race time, s.
    pub race_time_s: f64,
    /// True if the plan's race counts.
    pub feasible: bool,
    /// Why not, if not.
    pub violation: Option<String>,
    /// SOC that must remain at the end.
    pub soc_reserve: f64,
    /// The speed error of the tolerance bands, km/h.
    pub delta_kmh: f64,
    /// One page per attack run.
    pub attacks: Vec<AttackCard>,
    /// The recovery search's figures, one per end of an attack but the last.
    pub recovery: Vec<MarkerRecovery>,
    /// The plan's odds on the uncertain car and what to watch (`optimise --robust` folders).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustNote>,
}

/// Computes the card of `plan` on the scenario's car and track under `rules`.
pub fn build_card(
    sc: &Scenario,
    plan: &RaceStrategy,
    rules: &RaceRules,
    source: &str,
    settings: &CardSettings,
) -> Result<DriverCard, CardError> {
    if plan.attacks.len() < rules.attacks {
        return Err(CardError::Plan(format!(
            "the plan has {} attacks, the race {}",
            plan.attacks.len(),
            rules.attacks
        )));
    }
    let (car, track, kernel, params) = (&sc.car, &sc.track, sc.kernel(), &sc.car.params);
    let (corners, lap) = (&track.corners, track.length_m);
    let strategies = plan.attack_strategies();
    let (runs, outcome) = run_race(car, track, &kernel, params, &strategies, rules);
    let lists: Vec<Vec<ActionRow>> = runs
        .iter()
        .map(|r| actions(&r.trace, corners, lap))
        .collect();

    let mut pages = Vec::new();
    let mut carried: Option<Carried> = None;
    for (a, run) in runs.iter().enumerate() {
        let start = next_start(car, rules, &strategies[a], carried);
        let held: Vec<usize> = (0..lists[a].len())
            .filter(|&k| matches!(lists[a][k].action, super::actions::Action::HoldSpeed { .. }))
            .collect();
        let bands: Vec<Stretch> = held
            .iter()
            .map(|&k| Stretch {
                mark_m: lists[a][k].start_m,
                from_m: lists[a][k].start_m,
                to_m: lists[a][k].end_m,
            })
            .collect();
        let (_, t) = tolerances(
            car,
            track,
            &kernel,
            params,
            &strategies[a],
            &start,
            &bands,
            settings.delta_mps,
        );
        let rows = lists[a]
            .iter()
            .enumerate()
            .map(|(k, r)| CardRow {
                row: r.clone(),
                tolerance: held.iter().position(|&h| h == k).map(|p| t[p]),
            })
            .collect();
        let strip_svg = svg_string(&CardStrip {
            track,
            speeds: runs
                .iter()
                .map(|r| (&r.trace.distance_m[..], &r.trace.speed_mps[..]))
                .collect(),
            attack: a,
            marks_m: lists[a].iter().map(|r| r.start_m).collect(),
        })?;
        pages.push(AttackCard {
            attack: a + 1,
            summary: run.summary,
            rows,
            recovery: Vec::new(),
            strip_svg,
        });
        carried = Some(Carried::of(&run.end));
    }

    let recovery = recovery_rules(
        car,
        track,
        &kernel,
        params,
        plan,
        rules,
        &runs,
        &settings.recovery,
    )?;
    for m in &recovery {
        let k = m.after_attack;
        let left = RaceRules {
            attacks: rules.attacks - k,
            ..*rules
        };
        for c in &m.cases {
            let mut p = plan.clone();
            for ch in &c.changes {
                let at = &mut p.attacks[ch.attack - 1];
                at.speed_scale *= ch.speed_factor;
                at.cap_scale *= ch.cap_factor;
            }
            let from = Carried {
                soc: Carried::of(&runs[k - 1].end).soc - c.soc_deficit,
                ..Carried::of(&runs[k - 1].end)
            };
            let (rest, _) = run_race_from(
                car,
                track,
                &kernel,
                params,
                &p.attack_strategies()[k..],
                &left,
                Some(from),
            );
            for (j, r) in rest.iter().enumerate() {
                let a = k + j;
                let Some(page) = pages.get_mut(a) else {
                    continue;
                };
                let mut ch = changes(&lists[a], &actions(&r.trace, corners, lap));
                ch.sort_by(|x, y| y.length_m().total_cmp(&x.length_m()));
                page.recovery.push(RecoveryRule {
                    after_attack: k,
                    soc_deficit: c.soc_deficit,
                    soc_start: c.soc_start,
                    words: ch.iter().map(|x| x.words(corners, lap)).collect(),
                    changes: ch,
                    rule_cost_s: c.rest_time_s - m.planned_rest_time_s,
                    rule_counts: c.feasible,
                    hold_cost_s: c.hold_time_s - m.planned_rest_time_s,
                    hold_counts: c.hold_feasible,
                    hold_violation: c.hold_violation.clone(),
                });
            }
        }
    }

    Ok(DriverCard {
        scenario: sc.file.name.clone(),
        source: source.to_string(),
        result_dir: String::new(),
        date: String::new(),
        race_time_s: outcome.total_time_s,
        feasible: outcome.feasible(),
        violation: outcome.violation.map(|v| v.to_string()),
        soc_reserve: rules.soc_reserve,
        delta_kmh: settings.delta_mps * 3.6,
        attacks: pages,
        recovery,
        robust: settings.robust.as_ref().map(|r| RobustNote {
            plan: r.plan.clone(),
            other: r.other.clone(),
            cars: r.cars,
            finish_prob: r.finish_prob,
            watch: watch(&r.drivers, &runs, track),
        }),
    })
}

/// Text for HTML.
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A short word for a lap that did not finish.
fn failure_word(status: LapStatus) -> &'static str {
    match status {
        LapStatus::BreakerTripped => "breaker trips",
        LapStatus::BatteryCutoff => "battery cut-off",
        LapStatus::Stalled => "car stalls",
        LapStatus::TimeLimit => "time limit",
        LapStatus::NumericalFailure => "numerical failure",
        LapStatus::Running | LapStatus::Finished => "?",
    }
}

fn outcome_text(feasible: bool, violation: &Option<String>) -> String {
    if feasible {
        "counts".into()
    } else {
        format!(
            "does NOT count: {}",
            esc(violation.as_deref().unwrap_or("—"))
        )
    }
}

/// The tolerance of a held speed, if it matters: `−1 km/h +0.4 s · +1 km/h −0.3 s`.
fn tolerance_text(t: &Tolerance, delta_kmh: f64) -> String {
    let one = |sign: char, n: &crate::opt::tolerance::Nudge| match n.status {
        LapStatus::Finished if n.lap_time_change_s.abs() >= TOLERANCE_SHOWN_S => Some(format!(
            "{sign}{delta_kmh:.0} km/h: {:+.1} s",
            n.lap_time_change_s
        )),
        LapStatus::Finished => None,
        other => Some(format!(
            "{sign}{delta_kmh:.0} km/h: {}",
            failure_word(other)
        )),
    };
    [one('−', &t.slow), one('+', &t.fast)]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(" · ")
}

/// The speed cell of a row: the held speed, or from → to.
fn speed_text(r: &ActionRow) -> String {
    use super::actions::Action;
    match r.action {
        Action::HoldSpeed { speed_kmh } => format!("{speed_kmh:.0}"),
        Action::Shift { .. } => format!("{:.0}", r.speed_kmh.0),
        _ => format!("{:.0}→{:.0}", r.speed_kmh.0, r.speed_kmh.1),
    }
}

fn gear_text(r: &ActionRow) -> String {
    if r.gear.0 == r.gear.1 {
        r.gear.0.to_string()
    } else {
        format!("{}→{}", r.gear.0, r.gear.1)
    }
}

/// One attack's page.
fn page_html(card: &DriverCard, p: &AttackCard, h: &mut String) {
    let n = card.attacks.len();
    let s = &p.summary;
    h.push_str(&format!(
        "<section class=\"page\" data-attack=\"{}\">\n<header><div class=\"badge\">{}</div>\
<h1>Attack {} of {} — lap {}</h1>\n<p class=\"meta\">{} · {} · {}</p>\n\
<p class=\"meta\">Race {} ({:.1} s), {}. This attack: SOC {:.3} → {:.3}, {:.1} Wh, peak {:.1} A, {} shifts.</p></header>\n",
        p.attack,
        p.attack,
        p.attack,
        n,
        mmss(s.lap_time_s),
        esc(&card.scenario),
        esc(&card.date),
        esc(&card.result_dir),
        mmss(card.race_time_s),
        card.race_time_s,
        outcome_text(card.feasible, &card.violation),
        s.soc_start,
        s.soc_end,
        s.energy_wh,
        s.max_battery_current_a,
        s.shifts,
    ));
    if let Some(r) = &card.robust {
        h.push_str(&robust_html(r));
    }
    h.push_str("<div class=\"strip\">\n");
    h.push_str(&p.strip_svg);
    h.push_str("\n</div>\n");
    h.push_str("<div class=\"cols\"><table class=\"actions\">\n<colgroup><col class=\"m\"><col class=\"w\"><col class=\"d\"><col class=\"v\"><col class=\"g\"></colgroup>\n<thead><tr><th>m</th><th class=\"l\">where</th><th class=\"l\">do</th><th>km/h</th><th>gear</th></tr></thead>\n<tbody>\n");
    for r in &p.rows {
        let row = &r.row;
        let kind = match row.action {
            super::actions::Action::HoldSpeed { .. } => "speed",
            super::actions::Action::HoldCurrent { .. } => "current",
            super::actions::Action::Coast => "coast",
            super::actions::Action::Brake { .. } => "brake",
            super::actions::Action::Shift { .. } => "shift",
        };
        let tol = r
            .tolerance
            .as_ref()
            .map(|t| tolerance_text(t, card.delta_kmh))
            .filter(|t| !t.is_empty())
            .map_or(String::new(), |t| {
                format!(" <span class=\"tol\">{t}</span>")
            });
        h.push_str(&format!(
            "<tr class=\"{kind}\" data-from=\"{:.1}\" data-to=\"{:.1}\"><td>{:.0}</td><td class=\"l\">{}</td><td class=\"l\"><b>{}</b>{}</td><td>{}</td><td>{}</td></tr>\n",
            row.start_m,
            row.end_m,
            row.start_m,
            esc(&row.short_place),
            esc(&row.action.words()),
            tol,
            speed_text(row),
            gear_text(row)
        ));
    }
    h.push_str("</tbody>\n</table></div>\n");
    if p.attack > 1 {
        h.push_str("<h2>If the SOC is behind the plan</h2>\n<ul class=\"recovery\">\n");
        if p.recovery.is_empty() {
            h.push_str("<li>No rule was computed.</li>\n");
        }
        for r in &p.recovery {
            let what = if r.words.is_empty() {
                "drive this attack as planned".to_string()
            } else {
                let mut w: Vec<String> =
                    r.words.iter().take(CHANGES_SHOWN).map(|x| esc(x)).collect();
                if r.words.len() > CHANGES_SHOWN {
                    w.push(format!("{} shorter changes", r.words.len() - CHANGES_SHOWN));
                }
                w.join("; ")
            };
            h.push_str(&format!(
                "<li data-after=\"{}\" data-deficit=\"{}\"><b>SOC after attack {} ≤ {:.3}</b> (plan − {:.2}): {}. \
Race <b>{:+.1} s</b> against the plan{}; holding the plan {}.</li>\n",
                r.after_attack,
                r.soc_deficit,
                r.after_attack,
                r.soc_start,
                r.soc_deficit,
                what,
                r.rule_cost_s,
                if r.rule_counts { "" } else { " (does NOT count)" },
                if r.hold_counts {
                    format!("{:+.1} s", r.hold_cost_s)
                } else {
                    outcome_text(false, &r.hold_violation)
                }
            ));
        }
        h.push_str("</ul>\n");
    }
    h.push_str(&format!(
        "<p class=\"note\">Every row is what the simulated car does on the plan. <b>hold km/h</b>: the speed target binds, \
the car stays within ±2 km/h; <b>hold A</b>: the current cap or a controller limiter binds, keep the ammeter there; \
<b>coast</b>: 0 A; <b>brake to</b>: the cornering limit; <b>shift</b>: at that point, through every gear between. \
Stretches under 50 m join a neighbour when the joined stretch still holds its promise. Tolerances (re-simulated): \
the lap-time change for holding the speed {0:.0} km/h lower / higher on that stretch, shown from {1:.1} s; + is slower. \
Recovery rules: the attacks left re-optimised from the lower SOC, then simulated.</p>\n</section>\n",
        card.delta_kmh, TOLERANCE_SHOWN_S
    ));
}

/// The card as one HTML document: one A4 page per attack (print CSS, the strips as inline SVG).
pub fn card_html(card: &DriverCard) -> String {
    let mut h = String::with_capacity(64 * 1024);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str(&format!(
        "<title>Driver's card — {}</title>\n",
        esc(&card.scenario)
    ));
    h.push_str(STYLE);
    h.push_str("</head>\n<body>\n");
    for p in &card.attacks {
        page_html(card, p, &mut h);
    }
    h.push_str("</body>\n</html>\n");
    h
}

const STYLE: &str = r#"<style>
@page { size: A4 portrait; margin: 8mm; }
* { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
body { font-family: "DejaVu Sans", Verdana, Arial, "Noto Sans CJK JP", "Hiragino Sans", "Yu Gothic", sans-serif; font-size: 10pt; color: #000; margin: 0; }
@media screen { body { max-width: 194mm; margin: 6mm auto; } section.page { border-bottom: 1mm dashed #888; margin-bottom: 6mm; } }
section.page { break-after: page; }
section.page:last-child { break-after: auto; }
header { position: relative; padding-left: 20mm; min-height: 16mm; }
.badge { position: absolute; left: 0; top: 0; width: 17mm; height: 15mm; background: #000; color: #fff; font-size: 34pt; font-weight: bold; text-align: center; line-height: 15mm; }
h1 { font-size: 16pt; margin: 0 0 0.5mm 0; }
h2 { font-size: 11pt; margin: 1.5mm 0 0.5mm 0; }
p { margin: 0.3mm 0; }
.meta { font-size: 9pt; }
.strip svg { width: 100%; height: auto; display: block; }
table { border-collapse: collapse; width: 100%; margin: 1mm 0; }
th, td { border-bottom: 0.2mm solid #999; padding: 0 0.8mm; text-align: right; white-space: nowrap; }
th { background: #ddd; font-weight: bold; }
div.cols { column-count: 2; column-gap: 4mm; column-fill: balance; }
table.actions { table-layout: fixed; }
col.m { width: 10mm; } col.w { width: 19mm; } col.d { width: 38mm; } col.v { width: 14mm; } col.g { width: 10mm; }
table.actions td, table.actions th { font-size: 10pt; line-height: 1.15; }
.l { text-align: left; }
td { overflow: hidden; }
tr.coast td { background: #eee; }
tr.brake td { background: #ccc; }
tr.shift td { font-style: italic; }
.tol { font-size: 8pt; display: block; white-space: normal; }
ul.recovery { margin: 0; padding-left: 4mm; font-size: 9pt; }
.robust { font-size: 9pt; } .robust p { margin: 0.5mm 0; } ul.watch { margin: 0; padding-left: 4mm; }
.note { font-size: 7.5pt; color: #222; margin-top: 0.5mm; }
tr { break-inside: avoid; }
</style>
"#;
