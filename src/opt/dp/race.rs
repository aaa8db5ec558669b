//! The race DP: the race's attacks under its rules, each attack's DP priced on the charge and
//! the breaker's heat, the prices searched by racing the exported strategies (docs/dp.md).
//!
//! **Each attack** is the one-attack DP ([`solve_lap`] or, with shift rules,
//! [`solve_lap_with_rules`]) whose stage cost is `Δt + λ_q · I Δt + λ_h · (I / I_rated)² Δt`
//! ([`Prices`]); the battery is taken at the stage's SOC along the previous solution, as in the
//! one-attack DP, and attack `a` starts at the SOC the DP's attack `a − 1` ends with.
//!
//! **The heat.** The breaker's heat is a two-node state (`model::breaker`: a fast node of 20 s and
//! a slow one of 600 s on kv40, both driven by `k² = (I / I_rated)²`). It does not enter the DP's
//! state (a fast node on a grid would multiply the work by the grid's size); the price is on the
//! quantity that drives both nodes, `∫ k² dt`. The race simulator then applies the controller's
//! I²t limiter (`controller.breaker_heat_limit`) and judges the heat, so an underpriced heat shows
//! up as a limiter that clips the current where the DP did not plan it, and a slower race.
//!
//! **The prices.** One heat price for every attack (the slow node keeps about
//! `e^{−(lap + rest)/τ₂}` ≈ 0.17 of an attack's heat over a rest, so the heat is nearly an
//! attack's own, and every attack drives the same lap), and one charge price, the charge being
//! one budget for the race, split across the attacks by a tilt ([`RacePrices`]): a coulomb drawn
//! early also lowers the voltage of every later stage, so its shadow price is higher early.
//! Besides the price, the one-attack DP applies the controller's I²t limiter at the breaker's
//! state along the solution (`Problem::limiter_cap_a`), as the simulator does.
//!
//! **The outer search** ([`RaceDp::search`]): a scan of charge and heat prices, then a compass
//! search from the best; every price set tried is raced in the ordinary race simulator (the race
//! rules: rests, carried SOC and heat, reserve, no trip), each attack with its own exported
//! strategy, and the fastest race that counts is kept. [`race_strategy`] writes the attacks
//! into one strategy file (each attack its own target, cap profile and gear sections).

use super::export::{ExportSettings, to_strategy};
use super::rules::{ShiftRules, solve_lap_with_rules};
use super::solve::DpSolution;
use super::{DpError, DpSettings, Prices, solve_lap};
use crate::model::Car;
use crate::model::profile::Profile;
use crate::model::shift::ThresholdShift;
use crate::model::track::Track;
use crate::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};
use crate::sim::race::{AttackStart, RaceOutcome, RaceRules, run_race};
use crate::sim::step::Kernel;

/// Coulombs in an ampere-hour.
const C_PER_AH: f64 = 3600.0;

/// The race's prices: one heat price, and a charge price tilted across the attacks.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RacePrices {
    /// λ_q, s per A·h drawn, in the middle attack.
    pub charge_s_per_ah: f64,
    /// λ_h, s per unit of `∫ (I / I_rated)² dt`.
    pub heat_s_per_k2s: f64,
    /// The attack split of the charge price: attack `a` of `A` pays
    /// `λ_q (1 + tilt (A − 1 − 2a) / (A − 1))` (0: the same in every attack).
    pub tilt: f64,
}

impl RacePrices {
    /// The prices of attack `a` of `attacks`.
    pub fn attack(&self, a: usize, attacks: usize) -> Prices {
        let w = if attacks > 1 {
            (attacks as f64 - 1.0 - 2.0 * a as f64) / (attacks as f64 - 1.0)
        } else {
            0.0
        };
        Prices {
            charge_s_per_c: (self.charge_s_per_ah * (1.0 + self.tilt * w)).max(0.0) / C_PER_AH,
            heat_s_per_k2s: self.heat_s_per_k2s,
        }
    }
}

/// How the race DP searches its prices: a scan of `charge_s_per_ah × heat_s_per_k2s` (tilt 0),
/// then a compass search from the best race that counts (each price moved up and down by its
/// step, the steps halved when no move gains), until `max_trials`.
#[derive(Debug, Clone, PartialEq)]
pub struct PriceSearch {
    /// Charge prices of the scan, s/(A·h).
    pub charge_s_per_ah: Vec<f64>,
    /// Heat prices of the scan.
    pub heat_s_per_k2s: Vec<f64>,
    /// First steps of the compass search: the charge price's factor, the heat price's and the
    /// tilt's additive steps.
    pub steps: (f64, f64, f64),
    /// Most trials in all.
    pub max_trials: usize,
}

impl Default for PriceSearch {
    fn default() -> Self {
        Self {
            charge_s_per_ah: vec![100.0, 200.0, 400.0],
            heat_s_per_k2s: vec![0.05, 0.1],
            steps: (1.5, 0.025, 0.3),
            max_trials: 24,
        }
    }
}

/// What the race DP solves.
#[derive(Debug, Clone, PartialEq)]
pub struct RaceDpSettings {
    /// The one-attack DP's grid, cap and iterations (`soc_start`, `start_speed_mps`,
    /// `breaker_start` and `prices` are set per attack).
    pub dp: DpSettings,
    /// The shift rules, or free shifts.
    pub shift_rules: Option<ShiftRules>,
    /// How a solution becomes a strategy.
    pub export: ExportSettings,
    /// The outer search.
    pub search: PriceSearch,
}

/// One price set tried: the DP's attacks, their strategy and its race.
#[derive(Debug, Clone)]
pub struct PriceTrial {
    /// The prices.
    pub prices: RacePrices,
    /// The DP's attacks in order.
    pub attacks: Vec<DpSolution>,
    /// The exported strategy.
    pub strategy: RaceStrategy,
    /// Its race in the race simulator.
    pub outcome: RaceOutcome,
    /// The race of each attack's own exported strategy (what [`Self::strategy`] holds too).
    pub exact_outcome: RaceOutcome,
}

impl PriceTrial {
    /// The DP's own race time (the sum of its attacks), s.
    pub fn dp_time_s(&self) -> f64 {
        self.attacks.iter().map(|a| a.time_s).sum()
    }

    /// The DP chain's SOC at the end.
    pub fn dp_final_soc(&self) -> f64 {
        self.attacks.last().map_or(f64::NAN, |a| a.final_soc)
    }

    /// The DP chain's charge, A·h.
    pub fn dp_charge_ah(&self) -> f64 {
        self.attacks.iter().map(|a| a.charge_c).sum::<f64>() / C_PER_AH
    }

    /// The trial in brief.
    pub fn summary(&self) -> TrialSummary {
        TrialSummary {
            prices: self.prices,
            dp_time_s: self.dp_time_s(),
            dp_final_soc: self.dp_final_soc(),
            raced_time_s: self.exact_outcome.total_time_s,
            counts: self.exact_outcome.feasible(),
            file_raced_time_s: self.outcome.total_time_s,
            file_counts: self.outcome.feasible(),
        }
    }

    /// The race DP's raced time, each attack with its own strategy, if that race counts, else
    /// infinity: what the outer search minimises.
    pub fn score_s(&self) -> f64 {
        if self.exact_outcome.feasible() {
            self.exact_outcome.total_time_s
        } else {
            f64::INFINITY
        }
    }
}

/// The race DP's result.
#[derive(Debug, Clone)]
pub struct RaceDpResult {
    /// The fastest trial whose race counts (`None`: no trial counted).
    pub best: Option<PriceTrial>,
    /// Every trial in order.
    pub trials: Vec<TrialSummary>,
}

/// One trial in brief.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrialSummary {
    /// The prices.
    pub prices: RacePrices,
    /// The DP's race time, s (infinite if the DP's chain could not finish).
    pub dp_time_s: f64,
    /// The DP chain's final SOC.
    pub dp_final_soc: f64,
    /// The raced time, each attack with its own strategy, s.
    pub raced_time_s: f64,
    /// True if that race counts.
    pub counts: bool,
    /// The raced time of the strategy file ([`race_strategy`]), s.
    pub file_raced_time_s: f64,
    /// True if that race counts.
    pub file_counts: bool,
}

/// The race's attacks solved in order at `prices`: attack `a` starts at the SOC the DP's attack
/// `a − 1` ends with.
pub fn solve_attacks(
    car: &Car,
    track: &Track,
    race: &RaceRules,
    s: &RaceDpSettings,
    prices: RacePrices,
) -> Result<Vec<DpSolution>, DpError> {
    let mut soc = race.initial_soc;
    let mut breaker = crate::model::breaker::BreakerState::default();
    let mut out = Vec::with_capacity(race.attacks);
    for a in 0..race.attacks {
        if soc <= 0.0 {
            return Err(DpError::Infeasible);
        }
        if a > 0 {
            car.breaker.cool(&mut breaker, race.rest_s);
        }
        let mut d = s.dp;
        d.soc_start = soc.min(1.0);
        d.prices = prices.attack(a, race.attacks);
        d.breaker_start = breaker;
        d.start_speed_mps = match race.start {
            AttackStart::Standing => 0.0,
            AttackStart::Flying(v) => v.unwrap_or(0.0),
        };
        let sol = match &s.shift_rules {
            Some(r) => solve_lap_with_rules(car, track, &d, r)?.solution,
            None => solve_lap(car, track, &d)?,
        };
        soc = sol.final_soc;
        breaker = sol.final_breaker;
        out.push(sol);
    }
    Ok(out)
}

/// The knots of all `profiles` in one increasing list (equal knots once).
fn union_knots<'a>(profiles: impl Iterator<Item = &'a KnotProfile>) -> Vec<f64> {
    let mut all: Vec<f64> = profiles
        .flat_map(|p| p.distance_m.iter().copied())
        .collect();
    all.sort_by(f64::total_cmp);
    all.dedup();
    all
}

/// `p` evaluated at `knots` (linear between its own knots, constant beyond its ends). Where
/// `knots` holds all of `p`'s own, the profile they give is `p` itself: a knot added inside
/// one of its segments lies on that segment's line (and on a constant run is that constant).
fn resample(p: &KnotProfile, knots: &[f64]) -> Vec<f64> {
    if p.distance_m.len() < 2 {
        return vec![p.values[0]; knots.len()];
    }
    let prof = Profile::from_knots(p.distance_m.clone(), p.values.clone())
        .expect("an exported profile's knots rise along the lap and its values are finite");
    knots.iter().map(|&x| prof.at(x)).collect()
}

/// The attacks as one race strategy in the strategy file's format, each attack driving its own
/// exported strategy ([`to_strategy`]): the targets and current caps at the union of the
/// attacks' knots (the first attack's as the shared profiles, each later attack's as its own
/// `target_mps` and `cap_a`), the first attack's gear sections as the shared ones and each later
/// attack's as its own `sections`.
pub fn race_strategy(
    attacks: &[DpSolution],
    lap_m: f64,
    base: &ThresholdShift,
    e: &ExportSettings,
) -> RaceStrategy {
    let own: Vec<RaceStrategy> = attacks
        .iter()
        .map(|sol| to_strategy(sol, lap_m, base, attacks.len(), e))
        .collect();
    let target_knots = union_knots(own.iter().map(|o| &o.target));
    let cap_knots = union_knots(own.iter().filter_map(|o| o.current_cap.as_ref()));
    let cap_of = |o: &RaceStrategy| {
        o.current_cap
            .as_ref()
            .map(|c| resample(c, &cap_knots))
            .expect("an exported strategy has a cap profile")
    };
    let mut st = own[0].clone();
    st.target = KnotProfile {
        values: resample(&own[0].target, &target_knots),
        distance_m: target_knots.clone(),
    };
    st.current_cap = Some(KnotProfile {
        values: cap_of(&own[0]),
        distance_m: cap_knots.clone(),
    });
    for (a, o) in own.iter().enumerate().skip(1) {
        st.attacks[a] = AttackPlan {
            target_mps: Some(resample(&o.target, &target_knots)),
            cap_a: Some(cap_of(o)),
            sections: Some(o.shift.sections.clone()),
            ..AttackPlan::default()
        };
    }
    st
}

/// Everything a trial needs.
pub struct RaceDp<'a> {
    /// The car.
    pub car: &'a Car,
    /// The lap.
    pub track: &'a Track,
    /// The simulator's constants.
    pub kernel: &'a Kernel,
    /// The race rules the strategies are judged by.
    pub race: &'a RaceRules,
    /// The thresholds outside the gear sections.
    pub base: &'a ThresholdShift,
    /// The settings.
    pub settings: &'a RaceDpSettings,
}

impl RaceDp<'_> {
    /// Solves, exports and races the attacks at `prices` (`Err`: the DP's chain cannot finish).
    pub fn trial(&self, prices: RacePrices) -> Result<PriceTrial, DpError> {
        let attacks = solve_attacks(self.car, self.track, self.race, self.settings, prices)?;
        let strategy = race_strategy(
            &attacks,
            self.track.length_m,
            self.base,
            &self.settings.export,
        );
        let (_, outcome) = run_race(
            self.car,
            self.track,
            self.kernel,
            &self.car.params,
            &strategy.attack_strategies(),
            self.race,
        );
        let own: Vec<_> = attacks
            .iter()
            .map(|a| {
                to_strategy(a, self.track.length_m, self.base, 1, &self.settings.export).attack(0)
            })
            .collect();
        let (_, exact_outcome) = run_race(
            self.car,
            self.track,
            self.kernel,
            &self.car.params,
            &own,
            self.race,
        );
        Ok(PriceTrial {
            prices,
            attacks,
            strategy,
            outcome,
            exact_outcome,
        })
    }

    /// The outer search over the prices ([`PriceSearch`]); `progress` is called after each trial
    /// with its summary and the best raced time so far.
    pub fn search(&self, progress: &dyn Fn(&TrialSummary, f64)) -> RaceDpResult {
        let ps = &self.settings.search;
        let mut best: Option<PriceTrial> = None;
        let mut trials: Vec<TrialSummary> = Vec::new();
        let mut run = |prices: RacePrices| -> f64 {
            if let Some(t) = trials.iter().find(|t| t.prices == prices) {
                return if t.counts {
                    t.raced_time_s
                } else {
                    f64::INFINITY
                };
            }
            let t = self.trial(prices).ok();
            let summary = t.as_ref().map_or(
                TrialSummary {
                    prices,
                    dp_time_s: f64::INFINITY,
                    dp_final_soc: f64::NAN,
                    raced_time_s: f64::INFINITY,
                    counts: false,
                    file_raced_time_s: f64::INFINITY,
                    file_counts: false,
                },
                PriceTrial::summary,
            );
            trials.push(summary);
            let score = t.as_ref().map_or(f64::INFINITY, PriceTrial::score_s);
            if score < best.as_ref().map_or(f64::INFINITY, PriceTrial::score_s) {
                best = t;
            }
            progress(
                &summary,
                best.as_ref().map_or(f64::INFINITY, PriceTrial::score_s),
            );
            score
        };
        let mut here = (RacePrices::default(), f64::INFINITY);
        for &charge_s_per_ah in &ps.charge_s_per_ah {
            for &heat_s_per_k2s in &ps.heat_s_per_k2s {
                let p = RacePrices {
                    charge_s_per_ah,
                    heat_s_per_k2s,
                    tilt: 0.0,
                };
                let t = run(p);
                if t < here.1 {
                    here = (p, t);
                }
            }
        }
        // Compass search from the best scanned race that counts.
        let (mut fq, mut dh, mut dt) = ps.steps;
        let mut count = ps.charge_s_per_ah.len() * ps.heat_s_per_k2s.len();
        while here.1.is_finite() && count < ps.max_trials && (fq > 1.02 || dh > 1e-3 || dt > 0.02) {
            let p = here.0;
            let moves = [
                RacePrices {
                    charge_s_per_ah: p.charge_s_per_ah * fq,
                    ..p
                },
                RacePrices {
                    charge_s_per_ah: p.charge_s_per_ah / fq,
                    ..p
                },
                RacePrices {
                    heat_s_per_k2s: p.heat_s_per_k2s + dh,
                    ..p
                },
                RacePrices {
                    heat_s_per_k2s: (p.heat_s_per_k2s - dh).max(0.0),
                    ..p
                },
                RacePrices {
                    tilt: (p.tilt + dt).min(0.95),
                    ..p
                },
                RacePrices {
                    tilt: (p.tilt - dt).max(-0.95),
                    ..p
                },
            ];
            let mut moved = false;
            for m in moves {
                if count >= ps.max_trials {
                    break;
                }
                count += 1;
                let t = run(m);
                if t < here.1 {
                    here = (m, t);
                    moved = true;
                    break;
                }
            }
            if !moved {
                fq = fq.sqrt();
                dh *= 0.5;
                dt *= 0.5;
            }
        }
        RaceDpResult { best, trials }
    }
}
