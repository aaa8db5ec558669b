//! Recovery rules: if the SOC after an attack is behind the plan, how to drive the attacks
//! left, found by re-optimising them from that state.
//!
//! After attack `k` the race goes on from the SOC and breaker heat the attack left (the
//! breaker cools over the rest, as in the race). For the state on the plan and for each SOC
//! deficit, the attacks left are re-optimised over a speed factor (multiplying their target
//! speeds) and a cap factor (multiplying their current caps) per attack, each attack left driven
//! as the race drives it (its own targets, caps and shift sections, [`RaceStrategy::attack`]):
//! first a grid of factors common to every attack left, then a pattern search over each attack's
//! own factors (each round one batch in the batch simulator: every factor one step up and one
//! step down; a round without a gain halves the steps). The cost is the race objective's
//! ([`super::objective::race_cost`]) over the attacks left, so a plan that does not count is
//! never preferred to one that does. The SOC is the state that matters: a lap time behind the
//! plan with the SOC on the plan changes nothing in what is best for the attacks left.

use super::objective::race_cost;
use crate::model::Car;
use crate::model::track::Track;
use crate::model::vehicle::VehicleParams;
use crate::sim::batch::{BatchError, Knots, LaneValues, ParamBatch, StrategyBatch};
use crate::sim::plan::RaceStrategy;
use crate::sim::race::{RaceOutcome, RaceRules, Violation};
use crate::sim::resume::{Carried, run_race_batch_from};
use crate::sim::{Kernel, LapRun};

/// How hard to search.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverySettings {
    /// SOC deficits to plan for (e.g. 0.02 and 0.05: the SOC 0.02 and 0.05 below the plan).
    pub soc_deficits: Vec<f64>,
    /// Range of the speed factor on the targets of the attacks left.
    pub speed_factor: (f64, f64),
    /// Range of the cap factor on their current caps.
    pub cap_factor: (f64, f64),
    /// Points per axis of the grid of common factors.
    pub grid_points: usize,
    /// Rounds of the pattern search.
    pub refine_rounds: usize,
}

impl Default for RecoverySettings {
    fn default() -> Self {
        Self {
            soc_deficits: vec![0.02, 0.05],
            speed_factor: (0.85, 1.10),
            cap_factor: (0.80, 1.20),
            grid_points: 9,
            refine_rounds: 8,
        }
    }
}

/// What to change in one attack left.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AttackChange {
    /// The attack, 1-based.
    pub attack: usize,
    /// Factor on the plan's target speeds.
    pub speed_factor: f64,
    /// Factor on the plan's current caps.
    pub cap_factor: f64,
    /// The plan's highest target of this attack (on the straights), km/h.
    pub top_target_kmh: f64,
    /// Change of that target, km/h (negative: hold less).
    pub speed_change_kmh: f64,
    /// The plan's mean current cap over the lap (by distance), A; `None` without a cap profile.
    pub plan_mean_cap_a: Option<f64>,
    /// The new mean cap, A.
    pub mean_cap_a: Option<f64>,
    /// This attack's time, s.
    pub lap_time_s: f64,
    /// SOC at its end.
    pub soc_end: f64,
}

/// The attacks left, re-optimised from one state.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecoveryCase {
    /// SOC below the plan at the marker.
    pub soc_deficit: f64,
    /// SOC at the marker.
    pub soc_start: f64,
    /// What to change, per attack left.
    pub changes: Vec<AttackChange>,
    /// Time of the attacks left, re-optimised, s.
    pub rest_time_s: f64,
    /// True if the race still counts.
    pub feasible: bool,
    /// Why not, if not.
    pub violation: Option<String>,
    /// SOC at the end of the race.
    pub soc_end: f64,
    /// Holding the plan from this state instead: time of the attacks left, s.
    pub hold_time_s: f64,
    /// Holding the plan: true if the race counts.
    pub hold_feasible: bool,
    /// Holding the plan: why not, if not.
    pub hold_violation: Option<String>,
    /// Holding the plan: SOC at the end.
    pub hold_soc_end: f64,
    /// Races simulated for this case.
    pub evaluations: u64,
}

/// The recovery rules at one marker: the end of an attack.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MarkerRecovery {
    /// The attack just finished, 1-based.
    pub after_attack: usize,
    /// The SOC the plan has there.
    pub planned_soc: f64,
    /// The plan's time for the attacks left, s.
    pub planned_rest_time_s: f64,
    /// Re-optimised from the state on the plan (the reference of the time losses).
    pub on_plan: RecoveryCase,
    /// One per SOC deficit.
    pub cases: Vec<RecoveryCase>,
}

impl MarkerRecovery {
    /// Time lost over the attacks left by a case, against the re-optimised plan, s.
    pub fn loss_s(&self, case: &RecoveryCase) -> f64 {
        case.rest_time_s - self.on_plan.rest_time_s
    }

    /// What 1 % of SOC is worth here, s (from the smallest deficit whose race counts).
    pub fn soc_price_s_per_pct(&self) -> Option<f64> {
        self.cases
            .iter()
            .filter(|c| c.feasible && c.soc_deficit > 0.0)
            .min_by(|a, b| a.soc_deficit.total_cmp(&b.soc_deficit))
            .map(|c| self.loss_s(c) / (100.0 * c.soc_deficit))
    }
}

/// Knots of a profile for the batch simulator (a single value becomes a flat line over the lap).
fn knots(what: &'static str, d: &[f64], lap_m: f64) -> Result<Knots, BatchError> {
    if d.len() >= 2 {
        Knots::new(what, d.to_vec())
    } else {
        Knots::new(what, vec![0.0, lap_m])
    }
}

fn widen(v: Vec<f64>, n: usize) -> Vec<f64> {
    if v.len() == 1 && n == 2 {
        vec![v[0], v[0]]
    } else {
        v
    }
}

/// Distance-weighted mean of a profile given at knots (linear in between, flat beyond), over
/// `[0, lap_m]`.
fn mean_over_lap(d: &[f64], v: &[f64], lap_m: f64) -> f64 {
    if d.len() < 2 {
        return v[0];
    }
    let mut area = v[0] * d[0].max(0.0) + v[v.len() - 1] * (lap_m - d[d.len() - 1]).max(0.0);
    for i in 0..d.len() - 1 {
        area += 0.5 * (v[i] + v[i + 1]) * (d[i + 1] - d[i]);
    }
    area / lap_m
}

/// The search of one marker.
struct Rest<'a> {
    car: &'a Car,
    track: &'a Track,
    kernel: &'a Kernel,
    params: &'a VehicleParams,
    plan: &'a RaceStrategy,
    /// Rules of the attacks left.
    rules: RaceRules,
    /// Index of the first attack left, 0-based.
    first: usize,
    /// Carried into the first attack left.
    carried: Carried,
    settings: &'a RecoverySettings,
    target_knots: Knots,
    cap_knots: Option<Knots>,
}

impl Rest<'_> {
    fn attacks_left(&self) -> usize {
        self.rules.attacks
    }

    fn has_cap(&self) -> bool {
        self.cap_knots.is_some()
    }

    /// Races of candidate factor vectors `[speed_1, cap_1, speed_2, cap_2, …]`.
    fn evaluate(
        &self,
        from: Carried,
        cands: &[Vec<f64>],
    ) -> Result<Vec<(f64, RaceOutcome)>, BatchError> {
        let lap = self.track.length_m;
        let nt = self.target_knots.len();
        let nc = self.cap_knots.as_ref().map_or(0, Knots::len);
        let mut batches = Vec::with_capacity(self.attacks_left());
        for j in 0..self.attacks_left() {
            let a = self.first + j;
            let target = widen(self.plan.attack_target_mps(a), nt);
            let cap = widen(self.plan.attack_cap_a(a), nc);
            // The attack's own shift (its own sections, if it has them), as the race drives it.
            let shift = self.plan.attack_shift(a);
            let section_rules = shift.section_rules();
            let mut b = StrategyBatch::new(
                self.car.drivetrain.gears(),
                self.target_knots.clone(),
                self.cap_knots.clone(),
                shift.section_spans(),
            );
            b.reserve(cands.len());
            for c in cands {
                let t: Vec<f64> = target.iter().map(|v| v * c[2 * j]).collect();
                let k: Vec<f64> = cap.iter().map(|v| v * c[2 * j + 1]).collect();
                b.push(&LaneValues {
                    target_mps: &t,
                    cap_a: &k,
                    up_rpm: &shift.base.up_rpm,
                    down_rpm: &shift.base.down_rpm,
                    rules: &section_rules,
                })?;
            }
            batches.push(b);
        }
        let refs: Vec<&StrategyBatch> = batches.iter().collect();
        let (outcomes, _) = run_race_batch_from(
            self.car,
            self.track,
            self.kernel,
            &ParamBatch::uniform(self.params, cands.len()),
            &refs,
            &self.rules,
            Some(from),
        );
        Ok(outcomes
            .into_iter()
            .map(|o| (race_cost(&o, &self.rules, lap), o))
            .collect())
    }

    /// Re-optimises the attacks left from the SOC on the plan less `soc_deficit`.
    fn search(&self, soc_deficit: f64) -> Result<RecoveryCase, BatchError> {
        let s = self.settings;
        let m = self.attacks_left();
        let from = Carried {
            soc: self.carried.soc - soc_deficit,
            ..self.carried
        };
        let lerp = |r: (f64, f64), t: f64| r.0 + (r.1 - r.0) * t;
        let g = s.grid_points.max(2);
        let hold = vec![1.0; 2 * m];
        let mut cands = vec![hold.clone()];
        for i in 0..g {
            let kv = lerp(s.speed_factor, i as f64 / (g - 1) as f64);
            let caps: Vec<f64> = if self.has_cap() {
                (0..g)
                    .map(|j| lerp(s.cap_factor, j as f64 / (g - 1) as f64))
                    .collect()
            } else {
                vec![1.0]
            };
            for kc in caps {
                cands.push((0..m).flat_map(|_| [kv, kc]).collect());
            }
        }
        let scored = self.evaluate(from, &cands)?;
        let mut evaluations = cands.len() as u64;
        let hold_outcome = scored[0].1.clone();
        let (mut best_x, (mut best_cost, mut best_o)) = cands
            .into_iter()
            .zip(scored)
            .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
            // `cands` starts with the plan itself, so it is never empty.
            .expect("at least the plan");
        let ranges = [s.speed_factor, s.cap_factor];
        let mut step: Vec<f64> = (0..2 * m)
            .map(|d| (ranges[d % 2].1 - ranges[d % 2].0) / (g - 1) as f64)
            .collect();
        for _ in 0..s.refine_rounds {
            let mut cands = Vec::new();
            for d in 0..2 * m {
                if d % 2 == 1 && !self.has_cap() {
                    continue;
                }
                let r = ranges[d % 2];
                for sign in [-1.0, 1.0] {
                    let mut x = best_x.clone();
                    x[d] = (x[d] + sign * step[d]).clamp(r.0, r.1);
                    if x[d] != best_x[d] {
                        cands.push(x);
                    }
                }
            }
            if cands.is_empty() {
                break;
            }
            let scored = self.evaluate(from, &cands)?;
            evaluations += cands.len() as u64;
            let (x, (c, o)) = cands
                .into_iter()
                .zip(scored)
                .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
                .expect("candidates");
            if c < best_cost {
                (best_x, best_cost, best_o) = (x, c, o);
            } else {
                step.iter_mut().for_each(|v| *v *= 0.5);
            }
        }
        let lap = self.track.length_m;
        let changes = (0..m)
            .map(|j| {
                let a = self.first + j;
                let top = self
                    .plan
                    .attack_target_mps(a)
                    .into_iter()
                    .fold(0.0, f64::max)
                    * 3.6;
                let cap = self
                    .plan
                    .current_cap
                    .as_ref()
                    .map(|c| mean_over_lap(&c.distance_m, &self.plan.attack_cap_a(a), lap));
                let (kv, kc) = (best_x[2 * j], best_x[2 * j + 1]);
                let lapped = best_o.attacks.get(j);
                AttackChange {
                    attack: a + 1,
                    speed_factor: kv,
                    cap_factor: kc,
                    top_target_kmh: top,
                    speed_change_kmh: (kv - 1.0) * top,
                    plan_mean_cap_a: cap,
                    mean_cap_a: cap.map(|c| c * kc),
                    lap_time_s: lapped.map_or(f64::NAN, |l| l.lap_time_s),
                    soc_end: lapped.map_or(f64::NAN, |l| l.soc_end),
                }
            })
            .collect();
        // The rest-race counts its attacks from 0: say them as the race does.
        let said = |o: &RaceOutcome| {
            o.violation
                .map(|v| match v {
                    Violation::Unfinished {
                        attack,
                        status,
                        distance_m,
                    } => Violation::Unfinished {
                        attack: attack + self.first,
                        status,
                        distance_m,
                    },
                    other => other,
                })
                .map(|v| v.to_string())
        };
        Ok(RecoveryCase {
            soc_deficit,
            soc_start: from.soc,
            changes,
            rest_time_s: best_o.total_time_s,
            feasible: best_o.feasible(),
            violation: said(&best_o),
            soc_end: best_o.soc_end(),
            hold_time_s: hold_outcome.total_time_s,
            hold_feasible: hold_outcome.feasible(),
            hold_violation: said(&hold_outcome),
            hold_soc_end: hold_outcome.soc_end(),
            evaluations,
        })
    }
}

/// The recovery rules of a race run with `plan`: for the end of every attack but the last (as
/// `runs`, the plan's race, left it), the attacks left re-optimised from the state on the plan
/// and from each SOC deficit of `settings`.
#[allow(clippy::too_many_arguments)]
pub fn recovery_rules(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    params: &VehicleParams,
    plan: &RaceStrategy,
    rules: &RaceRules,
    runs: &[LapRun],
    settings: &RecoverySettings,
) -> Result<Vec<MarkerRecovery>, BatchError> {
    let lap = track.length_m;
    let mut out = Vec::new();
    for k in 1..rules.attacks.min(runs.len() + 1) {
        let end = &runs[k - 1];
        if !end.summary.finished() {
            break;
        }
        let rest = Rest {
            car,
            track,
            kernel,
            params,
            plan,
            rules: RaceRules {
                attacks: rules.attacks - k,
                ..*rules
            },
            first: k,
            carried: Carried::of(&end.end),
            settings,
            target_knots: knots("target", &plan.target.distance_m, lap)?,
            cap_knots: plan
                .current_cap
                .as_ref()
                .map(|c| knots("cap", &c.distance_m, lap))
                .transpose()?,
        };
        let on_plan = rest.search(0.0)?;
        let cases = settings
            .soc_deficits
            .iter()
            .map(|&d| rest.search(d))
            .collect::<Result<Vec<_>, _>>()?;
        out.push(MarkerRecovery {
            after_attack: k,
            planned_soc: end.end.soc,
            planned_rest_time_s: on_plan.hold_time_s,
            on_plan,
            cases,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::mean_over_lap;

    #[test]
    fn mean_of_a_knot_profile() {
        // 4 A for the first half, ramping to 6 A at the end: mean 4.5 A.
        let m = mean_over_lap(&[0.0, 50.0, 100.0], &[4.0, 4.0, 6.0], 100.0);
        assert!((m - 4.5).abs() < 1e-12);
        assert_eq!(mean_over_lap(&[0.0], &[5.0], 100.0), 5.0);
    }
}
