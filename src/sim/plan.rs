//! What the driver does over a race: the strategy the simulators drive, attack by attack.
//!
//! A [`RaceStrategy`] holds a shift strategy, a target-speed profile and an optional
//! battery-current-cap profile by distance (knots, linear in between), shared by the attacks,
//! with a per-attack scale on speed and cap (or a per-attack target or cap profile at the
//! shared knots, and per-attack shift sections). The searches'
//! decision vector over such strategies is `opt::strategy::StrategySpace`.

use super::step::Strategy;
use crate::model::profile::Profile;
use crate::model::shift::{ShiftSection, ThresholdShift};
use crate::model::table::TableError;

/// A profile given at knots, linear in between and constant beyond the ends.
#[derive(Debug, Clone, PartialEq)]
pub struct KnotProfile {
    /// Knot positions, m (increasing).
    pub distance_m: Vec<f64>,
    /// Values at the knots.
    pub values: Vec<f64>,
}

/// What changes from one attack to the next.
#[derive(Debug, Clone, PartialEq)]
pub struct AttackPlan {
    /// Multiplies the target speeds.
    pub speed_scale: f64,
    /// Multiplies the current caps.
    pub cap_scale: f64,
    /// This attack's own target speeds at the shared knots, m/s (replaces the shared profile).
    pub target_mps: Option<Vec<f64>>,
    /// This attack's own battery-current caps at the shared cap knots, A (replaces the shared
    /// cap profile's values; `cap_scale` still multiplies them). Needs a cap profile.
    pub cap_a: Option<Vec<f64>>,
    /// This attack's own shift sections (replace the shared strategy's sections; its base
    /// thresholds stay).
    pub sections: Option<Vec<ShiftSection>>,
}

impl Default for AttackPlan {
    fn default() -> Self {
        Self {
            speed_scale: 1.0,
            cap_scale: 1.0,
            target_mps: None,
            cap_a: None,
            sections: None,
        }
    }
}

/// A strategy for a whole race.
#[derive(Debug, Clone, PartialEq)]
pub struct RaceStrategy {
    /// Gear-shift strategy (the same in every attack).
    pub shift: ThresholdShift,
    /// Target speed, m/s.
    pub target: KnotProfile,
    /// Battery-current cap, A (`None`: the controller's default limit).
    pub current_cap: Option<KnotProfile>,
    /// One plan per attack.
    pub attacks: Vec<AttackPlan>,
}

impl RaceStrategy {
    /// The target speeds of attack `a` at the knots, m/s.
    pub fn attack_target_mps(&self, a: usize) -> Vec<f64> {
        let p = &self.attacks[a];
        let base = p.target_mps.as_ref().unwrap_or(&self.target.values);
        base.iter().map(|v| (v * p.speed_scale).max(0.0)).collect()
    }

    /// The current caps of attack `a` at the cap knots, A (empty without a cap profile).
    pub fn attack_cap_a(&self, a: usize) -> Vec<f64> {
        let p = &self.attacks[a];
        self.current_cap.as_ref().map_or(Vec::new(), |c| {
            p.cap_a
                .as_ref()
                .unwrap_or(&c.values)
                .iter()
                .map(|v| (v * p.cap_scale).max(0.0))
                .collect()
        })
    }

    /// Every attack's profiles as the simulators take them (strictly increasing knots, one
    /// finite value per knot), or the first reason why not. [`RaceStrategy::attack`] relies on it.
    pub fn check(&self) -> Result<(), TableError> {
        for a in 0..self.attacks.len() {
            if let (Some(own), None) = (&self.attacks[a].cap_a, &self.current_cap) {
                return Err(TableError::LengthMismatch {
                    what: "attack caps without a cap profile",
                    expected: 0,
                    got: own.len(),
                });
            }
            let mut profiles = vec![(&self.target.distance_m, self.attack_target_mps(a))];
            if let Some(c) = &self.current_cap {
                profiles.push((&c.distance_m, self.attack_cap_a(a)));
            }
            for (d, v) in profiles {
                if v.len() != d.len() || v.is_empty() {
                    return Err(TableError::LengthMismatch {
                        what: "attack profile",
                        expected: d.len().max(1),
                        got: v.len(),
                    });
                }
                if d.len() >= 2 {
                    Profile::from_knots(d.to_vec(), v)?;
                } else if !v[0].is_finite() {
                    return Err(TableError::NotFinite {
                        what: "attack profile",
                        index: 0,
                        value: v[0],
                    });
                }
            }
        }
        Ok(())
    }

    /// The strategy the simulators drive in attack `a`.
    pub fn attack(&self, a: usize) -> Strategy<ThresholdShift> {
        let profile = |d: &[f64], v: Vec<f64>| {
            if d.len() < 2 {
                Profile::Constant(v[0])
            } else {
                // Unreachable from input: a strategy file passes `io::strategy_file::
                // load_strategy`, which range-checks every knot and value and ends with
                // `check()`; the searches decode clamped vectors at `even_knots` (strictly
                // increasing for a lap over 10 m, the scenario's minimum), and a scale of a finite
                // value stays finite (`max(0.0)` turns NaN into 0). evlap-py loads files alike.
                Profile::from_knots(d.to_vec(), v).expect("knots checked by RaceStrategy::check")
            }
        };
        Strategy {
            target_speed_mps: profile(&self.target.distance_m, self.attack_target_mps(a)),
            battery_current_cap_a: self
                .current_cap
                .as_ref()
                .map(|c| profile(&c.distance_m, self.attack_cap_a(a))),
            shift: self.attack_shift(a),
        }
    }

    /// The shift strategy of attack `a`: the shared one, with the attack's own sections if it
    /// has them.
    pub fn attack_shift(&self, a: usize) -> ThresholdShift {
        match &self.attacks[a].sections {
            None => self.shift.clone(),
            Some(s) => ThresholdShift {
                base: self.shift.base.clone(),
                sections: s.clone(),
            },
        }
    }

    /// The strategies of every attack.
    pub fn attack_strategies(&self) -> Vec<Strategy<ThresholdShift>> {
        (0..self.attacks.len()).map(|a| self.attack(a)).collect()
    }
}
