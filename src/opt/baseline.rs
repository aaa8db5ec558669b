//! The paper's way to drive a race: its shift thresholds and one constant target speed, tuned to
//! be as fast as the race rules allow. The reference the searches must beat, and their first seed.

use argmin::core::Error;

use super::objective::RaceProblem;
use crate::model::shift::ThresholdShift;
use crate::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};
use crate::sim::race::RaceOutcome;

/// A constant-target race.
#[derive(Debug, Clone, PartialEq)]
pub struct Baseline {
    /// The target speed, m/s.
    pub target_mps: f64,
    /// Its decision vector in the problem's space.
    pub x: Vec<f64>,
    /// Its cost, s.
    pub cost: f64,
    /// Its race.
    pub outcome: RaceOutcome,
}

/// The strategy "hold `target_mps` everywhere, draw up to `cap_a`, shift by `shift`".
pub fn constant_strategy(
    shift: &ThresholdShift,
    lap_m: f64,
    target_mps: f64,
    cap_a: f64,
    attacks: usize,
) -> RaceStrategy {
    RaceStrategy {
        shift: shift.clone(),
        target: KnotProfile {
            distance_m: vec![0.0, lap_m],
            values: vec![target_mps, target_mps],
        },
        current_cap: Some(KnotProfile {
            distance_m: vec![0.0, lap_m],
            values: vec![cap_a, cap_a],
        }),
        attacks: vec![AttackPlan::default(); attacks],
    }
}

/// What tuning the constant target found.
#[derive(Debug, Clone, PartialEq)]
pub enum Tuned {
    /// The fastest constant target whose race counts.
    Counts(Baseline),
    /// No constant target makes the race count: the one whose race comes closest.
    Closest(Baseline),
}

/// The fastest constant target (to ~0.1 km/h within the space's speed range) whose race counts,
/// with the shift strategy `shift` and the controller's battery-current limit `cap_a`; or, if no
/// constant target makes the race count, the one whose race comes closest (lowest cost).
pub fn tune_constant_target(
    problem: &RaceProblem,
    shift: &ThresholdShift,
    cap_a: f64,
) -> Result<Tuned, Error> {
    let (lo, hi) = problem.space.speed_mps;
    let lap = problem.track.length_m;
    let attacks = problem.rules.attacks;
    let candidate = |v: f64| {
        problem
            .space
            .encode(&constant_strategy(shift, lap, v, cap_a, attacks))
    };
    let mut speeds: Vec<f64> = (0..32).map(|i| lo + (hi - lo) * i as f64 / 31.0).collect();
    let mut best_feasible: Option<Baseline> = None;
    let mut least_bad: Option<Baseline> = None;
    for round in 0..2 {
        let xs: Vec<Vec<f64>> = speeds.iter().map(|&v| candidate(v)).collect();
        let scored = problem.evaluate(&xs)?;
        for ((v, x), (cost, outcome)) in speeds.iter().zip(xs).zip(scored) {
            let b = Baseline {
                target_mps: *v,
                x,
                cost,
                outcome,
            };
            if b.outcome.feasible() {
                if best_feasible.as_ref().is_none_or(|f| b.cost < f.cost) {
                    best_feasible = Some(b);
                }
            } else if least_bad.as_ref().is_none_or(|f| b.cost < f.cost) {
                least_bad = Some(b);
            }
        }
        if round == 0 {
            // Refine around the fastest feasible speed (the race stops counting just above it).
            let Some(f) = &best_feasible else { break };
            let step = (hi - lo) / 31.0;
            speeds = (0..32)
                .map(|i| (f.target_mps - step + 2.0 * step * i as f64 / 31.0).clamp(lo, hi))
                .collect();
        }
    }
    Ok(match best_feasible {
        Some(b) => Tuned::Counts(b),
        // The speed grid above has at least one point, and every raced point sets `least_bad`.
        None => Tuned::Closest(least_bad.expect("at least one candidate was raced")),
    })
}

/// Seeds from the lower bound's speed profile: the first attack's profile at the space's target
/// knots times each of `factors`, the later attacks scaled by their mean speed relative to the
/// first, the caps at the top of the space's range (the bound may draw up to it), and the shift
/// strategy `shift`.
pub fn bound_seeds(
    space: &super::strategy::StrategySpace,
    solution: &super::bound::BoundSolution,
    shift: &ThresholdShift,
    factors: &[f64],
) -> Vec<Vec<f64>> {
    let Ok(first) = solution.seed_profile(0) else {
        return Vec::new();
    };
    let mean = |a: usize| {
        let v = &solution.attacks[a].segment_speed_mps;
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let lap = *space.target_knots_m.last().unwrap_or(&0.0);
    factors
        .iter()
        .map(|f| {
            let mut s = constant_strategy(shift, lap, 0.0, space.cap_a.1, space.attacks);
            s.target = KnotProfile {
                distance_m: space.target_knots_m.clone(),
                values: space
                    .target_knots_m
                    .iter()
                    .map(|&d| f * first.at(d))
                    .collect(),
            };
            for (a, plan) in s.attacks.iter_mut().enumerate().skip(1) {
                if a < solution.attacks.len() {
                    plan.speed_scale = mean(a) / mean(0);
                }
            }
            space.encode(&s)
        })
        .collect()
}
