//! The bounded decision vector the searches move.
//!
//! A [`StrategySpace`] maps a [`RaceStrategy`] (what the simulator drives over a race: see
//! [`crate::sim::plan`]) to and from a vector `x` inside box bounds.

use crate::model::Car;
use crate::model::profile::Profile;
use crate::model::shift::{SectionRule, ShiftSection, ThresholdShift, Thresholds};
use crate::sim::batch::{BatchError, Knots, LaneValues, StrategyBatch};
pub use crate::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};

/// Which shift thresholds a search moves.
#[derive(Debug, Clone, PartialEq)]
pub enum ShiftSpace {
    /// Not searched.
    Fixed(ThresholdShift),
    /// One up threshold and one down/up ratio for all gears.
    Global {
        /// Up threshold range, rpm.
        up_rpm: (f64, f64),
        /// Down/up ratio range (below 1: hysteresis).
        down_ratio: (f64, f64),
    },
    /// An up threshold and a ratio per gear.
    PerGear {
        /// Up threshold range, rpm.
        up_rpm: (f64, f64),
        /// Down/up ratio range.
        down_ratio: (f64, f64),
    },
    /// A fixed strategy (the paper's thresholds) that holds a low gear in some sections: only
    /// each section's highest gear is searched ("hold a low gear on the steepest climbs").
    HoldLowGear {
        /// The thresholds everywhere (and inside the sections, below their highest gear).
        base: ThresholdShift,
        /// Section boundaries (start, end), m.
        sections: Vec<(f64, f64)>,
    },
    /// Global thresholds (or, with `per_gear`, a pair per gear) plus, in each track section, its
    /// own thresholds and highest gear.
    Sections {
        /// Up threshold range, rpm.
        up_rpm: (f64, f64),
        /// Down/up ratio range.
        down_ratio: (f64, f64),
        /// Section boundaries (start, end), m.
        sections: Vec<(f64, f64)>,
        /// Outside the sections, an up threshold and a ratio per gear rather than one pair.
        per_gear: bool,
    },
}

/// The box of strategies a search explores and its decision vector.
///
/// Layout of `x`: target speeds at the target knots; caps at the cap knots; shift variables;
/// then, for attacks 2.. (attack 1 is the reference), a speed scale and a cap scale each.
#[derive(Debug, Clone, PartialEq)]
pub struct StrategySpace {
    /// Gears of the car.
    pub gears: usize,
    /// Target knots, m.
    pub target_knots_m: Vec<f64>,
    /// Target speed range, m/s.
    pub speed_mps: (f64, f64),
    /// Cap knots, m (empty: no cap profile, the controller's default limit).
    pub cap_knots_m: Vec<f64>,
    /// Cap range, A.
    pub cap_a: (f64, f64),
    /// Shift variables.
    pub shift: ShiftSpace,
    /// Attacks in the race.
    pub attacks: usize,
    /// Range of the per-attack scales (`None`: every attack drives the same profiles).
    pub attack_scale: Option<(f64, f64)>,
}

impl StrategySpace {
    fn shift_dim(&self) -> usize {
        match &self.shift {
            ShiftSpace::Fixed(_) => 0,
            ShiftSpace::Global { .. } => 2,
            ShiftSpace::PerGear { .. } => 2 * self.gears,
            ShiftSpace::HoldLowGear { sections, .. } => sections.len(),
            ShiftSpace::Sections {
                sections, per_gear, ..
            } => 2 * if *per_gear { self.gears } else { 1 } + 3 * sections.len(),
        }
    }

    fn scale_dim(&self) -> usize {
        self.attack_scale
            .map_or(0, |_| 2 * self.attacks.saturating_sub(1))
    }

    /// The largest battery current any strategy of this space may be capped at, A: the top of
    /// the cap range times the largest per-attack scale (a bound must allow it).
    pub fn largest_cap_a(&self) -> f64 {
        self.cap_a.1 * self.largest_scale()
    }

    /// The fastest target speed any strategy of this space may set, m/s (a flying start at the
    /// target is no faster).
    pub fn fastest_target_mps(&self) -> f64 {
        self.speed_mps.1 * self.largest_scale()
    }

    fn largest_scale(&self) -> f64 {
        self.attack_scale.map_or(1.0, |s| s.1.max(1.0))
    }

    /// Length of the decision vector.
    pub fn dim(&self) -> usize {
        self.target_knots_m.len() + self.cap_knots_m.len() + self.shift_dim() + self.scale_dim()
    }

    /// Lower and upper bounds of every variable.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = Vec::with_capacity(self.dim());
        let mut hi = Vec::with_capacity(self.dim());
        let mut push = |r: (f64, f64), n: usize| {
            lo.extend(std::iter::repeat_n(r.0, n));
            hi.extend(std::iter::repeat_n(r.1, n));
        };
        push(self.speed_mps, self.target_knots_m.len());
        push(self.cap_a, self.cap_knots_m.len());
        match &self.shift {
            ShiftSpace::Fixed(_) => {}
            ShiftSpace::Global { up_rpm, down_ratio } => {
                push(*up_rpm, 1);
                push(*down_ratio, 1);
            }
            ShiftSpace::PerGear { up_rpm, down_ratio } => {
                push(*up_rpm, self.gears);
                push(*down_ratio, self.gears);
            }
            ShiftSpace::HoldLowGear { sections, .. } => {
                push((1.0, self.gears as f64 + 0.999), sections.len())
            }
            ShiftSpace::Sections {
                up_rpm,
                down_ratio,
                sections,
                per_gear,
            } => {
                let n = if *per_gear { self.gears } else { 1 };
                push(*up_rpm, n);
                push(*down_ratio, n);
                for _ in sections {
                    push(*up_rpm, 1);
                    push(*down_ratio, 1);
                    // highest gear, continuous: floor(v) is the 1-based gear
                    push((1.0, self.gears as f64 + 0.999), 1);
                }
            }
        }
        if let Some(r) = self.attack_scale {
            push(r, self.scale_dim());
        }
        (lo, hi)
    }

    /// `x` moved inside the bounds.
    pub fn clamp(&self, x: &[f64]) -> Vec<f64> {
        let (lo, hi) = self.bounds();
        x.iter()
            .zip(lo.iter().zip(&hi))
            .map(|(v, (l, h))| v.max(*l).min(*h))
            .collect()
    }

    /// The strategy a decision vector stands for.
    pub fn decode(&self, x: &[f64]) -> RaceStrategy {
        assert_eq!(x.len(), self.dim(), "decision vector length");
        let (nt, nc) = (self.target_knots_m.len(), self.cap_knots_m.len());
        let target = KnotProfile {
            distance_m: self.target_knots_m.clone(),
            values: x[..nt].to_vec(),
        };
        let current_cap = (nc > 0).then(|| KnotProfile {
            distance_m: self.cap_knots_m.clone(),
            values: x[nt..nt + nc].to_vec(),
        });
        let mut k = nt + nc;
        let g = self.gears;
        let mut take = |n: usize| {
            let s = &x[k..k + n];
            k += n;
            s
        };
        let shift = match &self.shift {
            ShiftSpace::Fixed(s) => s.clone(),
            ShiftSpace::Global { .. } => {
                let v = take(2);
                ThresholdShift::global(g, v[0], v[0] * v[1])
            }
            ShiftSpace::PerGear { .. } => per_gear_thresholds(take(g), take(g)),
            ShiftSpace::HoldLowGear { base, sections } => {
                // The base's own sections (if any) give way to the searched ones.
                let mut s = ThresholdShift {
                    base: base.base.clone(),
                    sections: Vec::new(),
                };
                for (&(start_m, end_m), w) in sections.iter().zip(take(sections.len())) {
                    s.sections.push(ShiftSection {
                        start_m,
                        end_m,
                        rule: SectionRule {
                            up_rpm: base.base.up_rpm[0],
                            down_rpm: base.base.down_rpm[0],
                            max_gear: (w.floor() as usize).clamp(1, g) - 1,
                        },
                    });
                }
                s
            }
            ShiftSpace::Sections {
                sections, per_gear, ..
            } => {
                let mut s = if *per_gear {
                    per_gear_thresholds(take(g), take(g))
                } else {
                    let v = take(2);
                    ThresholdShift::global(g, v[0], v[0] * v[1])
                };
                for &(start_m, end_m) in sections {
                    let w = take(3);
                    s.sections.push(ShiftSection {
                        start_m,
                        end_m,
                        rule: SectionRule {
                            up_rpm: w[0],
                            down_rpm: w[0] * w[1],
                            max_gear: (w[2].floor() as usize).clamp(1, g) - 1,
                        },
                    });
                }
                s
            }
        };
        let mut attacks = vec![AttackPlan::default(); self.attacks];
        if self.attack_scale.is_some() {
            for a in attacks.iter_mut().skip(1) {
                let v = take(2);
                a.speed_scale = v[0];
                a.cap_scale = v[1];
            }
        }
        RaceStrategy {
            shift,
            target,
            current_cap,
            attacks,
        }
    }

    /// A decision vector for `s`, projected into this space: profiles resampled at the space's
    /// knots, thresholds read back where the space has them, and clamped to the bounds.
    pub fn encode(&self, s: &RaceStrategy) -> Vec<f64> {
        let sample = |p: &KnotProfile, at: &[f64]| -> Vec<f64> {
            let prof = if p.distance_m.len() < 2 {
                Profile::Constant(p.values[0])
            } else {
                // A RaceStrategy comes from load_strategy (checked: RaceStrategy::check) or
                // from decode at even knots.
                Profile::from_knots(p.distance_m.clone(), p.values.clone()).expect("valid knots")
            };
            at.iter().map(|&d| prof.at(d)).collect()
        };
        let mut x = sample(&s.target, &self.target_knots_m);
        if !self.cap_knots_m.is_empty() {
            match &s.current_cap {
                Some(c) => x.extend(sample(c, &self.cap_knots_m)),
                None => x.extend(std::iter::repeat_n(self.cap_a.1, self.cap_knots_m.len())),
            }
        }
        let ratio = |g: usize| s.shift.base.down_rpm[g] / s.shift.base.up_rpm[g];
        match &self.shift {
            ShiftSpace::Fixed(_) => {}
            ShiftSpace::Global { .. } => x.extend([s.shift.base.up_rpm[0], ratio(0)]),
            ShiftSpace::PerGear { .. } => {
                x.extend(&s.shift.base.up_rpm);
                x.extend((0..self.gears).map(ratio));
            }
            ShiftSpace::HoldLowGear { sections, .. } => {
                for &(a, b) in sections {
                    let g = s
                        .shift
                        .sections
                        .iter()
                        .find(|t| t.start_m == a && t.end_m == b);
                    x.push(g.map_or(self.gears as f64 + 0.5, |t| t.rule.max_gear as f64 + 1.5));
                }
            }
            ShiftSpace::Sections {
                sections, per_gear, ..
            } => {
                if *per_gear {
                    x.extend(&s.shift.base.up_rpm);
                    x.extend((0..self.gears).map(ratio));
                } else {
                    x.extend([s.shift.base.up_rpm[0], ratio(0)]);
                }
                for &(a, b) in sections {
                    match s
                        .shift
                        .sections
                        .iter()
                        .find(|t| t.start_m == a && t.end_m == b)
                    {
                        Some(t) => x.extend([
                            t.rule.up_rpm,
                            t.rule.down_rpm / t.rule.up_rpm,
                            t.rule.max_gear as f64 + 1.5,
                        ]),
                        None => {
                            x.extend([s.shift.base.up_rpm[0], ratio(0), self.gears as f64 + 0.5])
                        }
                    }
                }
            }
        }
        if self.attack_scale.is_some() {
            for a in 1..self.attacks {
                let p = s.attacks.get(a).cloned().unwrap_or_default();
                x.extend([p.speed_scale, p.cap_scale]);
            }
        }
        self.clamp(&x)
    }

    /// One strategy batch per attack for a population of decision vectors.
    pub fn batches<X: AsRef<[f64]>>(&self, xs: &[X]) -> Result<Vec<StrategyBatch>, BatchError> {
        let sections = match &self.shift {
            ShiftSpace::Sections { sections, .. } | ShiftSpace::HoldLowGear { sections, .. } => {
                sections.clone()
            }
            ShiftSpace::Fixed(s) => s.section_spans(),
            _ => Vec::new(),
        };
        let target_knots = Knots::new("target", self.target_knots_m.clone())?;
        let cap_knots = if self.cap_knots_m.is_empty() {
            None
        } else {
            Some(Knots::new("cap", self.cap_knots_m.clone())?)
        };
        let mut out: Vec<StrategyBatch> = (0..self.attacks)
            .map(|_| {
                StrategyBatch::new(
                    self.gears,
                    target_knots.clone(),
                    cap_knots.clone(),
                    sections.clone(),
                )
            })
            .collect();
        for b in &mut out {
            b.reserve(xs.len());
        }
        for x in xs {
            let s = self.decode(x.as_ref());
            let rules = s.shift.section_rules();
            for (a, b) in out.iter_mut().enumerate() {
                b.push(&LaneValues {
                    target_mps: &s.attack_target_mps(a),
                    cap_a: &s.attack_cap_a(a),
                    up_rpm: &s.shift.base.up_rpm,
                    down_rpm: &s.shift.base.down_rpm,
                    rules: &rules,
                })?;
            }
        }
        Ok(out)
    }
}

/// Thresholds per gear from each gear's up threshold (rpm) and down/up ratio, no sections.
fn per_gear_thresholds(up_rpm: &[f64], down_ratio: &[f64]) -> ThresholdShift {
    ThresholdShift {
        base: Thresholds {
            down_rpm: up_rpm.iter().zip(down_ratio).map(|(u, r)| u * r).collect(),
            up_rpm: up_rpm.to_vec(),
        },
        sections: Vec::new(),
    }
}

/// Range of the searched up thresholds, rpm.
pub const SHIFT_UP_RPM: (f64, f64) = (1800.0, 4000.0);
/// Range of the searched down/up threshold ratios.
pub const SHIFT_DOWN_RATIO: (f64, f64) = (0.3, 0.8);

/// Global thresholds in [`SHIFT_UP_RPM`] with a down/up ratio in [`SHIFT_DOWN_RATIO`].
pub const GLOBAL_SHIFT: ShiftSpace = ShiftSpace::Global {
    up_rpm: SHIFT_UP_RPM,
    down_ratio: SHIFT_DOWN_RATIO,
};

/// Thresholds per gear in the same ranges as [`GLOBAL_SHIFT`].
pub const PER_GEAR_SHIFT: ShiftSpace = ShiftSpace::PerGear {
    up_rpm: SHIFT_UP_RPM,
    down_ratio: SHIFT_DOWN_RATIO,
};

/// Length of a climb section (the steepest stretches of this length), m: compare-gears' sections
/// and those of `--shifts per-gear-climbs`.
pub const CLIMB_WINDOW_M: f64 = 250.0;
/// How many climbs are sections (compare-gears' default, `--shifts per-gear-climbs`).
pub const CLIMBS: usize = 3;

/// Thresholds per gear, and on each of the [`CLIMBS`] steepest [`CLIMB_WINDOW_M`] climbs of
/// `track` its own pair and highest gear, in the ranges of [`GLOBAL_SHIFT`].
pub fn per_gear_climbs_shift(track: &crate::model::track::Track) -> ShiftSpace {
    ShiftSpace::Sections {
        up_rpm: SHIFT_UP_RPM,
        down_ratio: SHIFT_DOWN_RATIO,
        sections: track.steepest_climbs(CLIMB_WINDOW_M, CLIMBS),
        per_gear: true,
    }
}

/// The default decision space for a car on a lap of `lap_m`: `target_knots` evenly spaced target speeds in
/// 15–75 km/h, `cap_knots` battery-current caps in 0 to 1.6 × the breaker rating, global shift
/// thresholds, and per-attack scales of 0.85–1.15.
pub fn default_space(
    car: &Car,
    lap_m: f64,
    attacks: usize,
    target_knots: usize,
    cap_knots: usize,
    shift: ShiftSpace,
) -> StrategySpace {
    let lap = lap_m;
    let rating = car.breaker.rated_current_a * car.battery.strings_in_parallel as f64;
    StrategySpace {
        gears: car.drivetrain.gears(),
        target_knots_m: even_knots(lap, target_knots),
        speed_mps: (15.0 / 3.6, 75.0 / 3.6),
        cap_knots_m: if cap_knots >= 2 {
            even_knots(lap, cap_knots)
        } else {
            Vec::new()
        },
        cap_a: (0.0, 1.6 * rating),
        shift,
        attacks,
        attack_scale: (attacks > 1).then_some((0.85, 1.15)),
    }
}

/// `n` knots evenly spaced over a lap of `lap_m`, the first at the line and the last at the end.
pub fn even_knots(lap_m: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    // The last knot is the lap length itself, not a product that may round below it.
    (0..n)
        .map(|i| {
            if i + 1 == n {
                lap_m
            } else {
                lap_m * i as f64 / (n - 1) as f64
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space(shift: ShiftSpace) -> StrategySpace {
        StrategySpace {
            gears: 8,
            target_knots_m: even_knots(5800.0, 6),
            speed_mps: (5.0, 20.0),
            cap_knots_m: even_knots(5800.0, 4),
            cap_a: (0.0, 8.0),
            shift,
            attacks: 3,
            attack_scale: Some((0.8, 1.2)),
        }
    }

    #[test]
    fn encode_inverts_decode_inside_the_box() {
        for shift in [
            ShiftSpace::Global {
                up_rpm: (2000.0, 3800.0),
                down_ratio: (0.3, 0.8),
            },
            ShiftSpace::PerGear {
                up_rpm: (2000.0, 3800.0),
                down_ratio: (0.3, 0.8),
            },
            ShiftSpace::Sections {
                up_rpm: (2000.0, 3800.0),
                down_ratio: (0.3, 0.8),
                sections: vec![(1250.0, 1500.0), (2750.0, 3000.0)],
                per_gear: false,
            },
            ShiftSpace::Sections {
                up_rpm: (2000.0, 3800.0),
                down_ratio: (0.3, 0.8),
                sections: vec![(1250.0, 1500.0), (2750.0, 3000.0)],
                per_gear: true,
            },
        ] {
            let sp = space(shift);
            let (lo, hi) = sp.bounds();
            assert_eq!(lo.len(), sp.dim());
            let x: Vec<f64> = lo
                .iter()
                .zip(&hi)
                .enumerate()
                .map(|(i, (l, h))| l + (h - l) * ((i as f64 * 0.37).fract() * 0.9 + 0.05))
                .collect();
            let back = sp.encode(&sp.decode(&x));
            for (i, (a, b)) in x.iter().zip(&back).enumerate() {
                // the highest-gear variables come back at the middle of their integer cell
                let tol = if (hi[i] - 8.999).abs() < 1e-9 {
                    1.0
                } else {
                    1e-9
                };
                assert!(
                    (a - b).abs() <= tol * a.abs().max(1.0),
                    "var {i}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn attack_scales_apply() {
        let sp = space(ShiftSpace::Global {
            up_rpm: (2000.0, 3800.0),
            down_ratio: (0.3, 0.8),
        });
        let mut x = sp.clamp(&vec![10.0; sp.dim()]);
        let n = x.len();
        x[n - 2] = 0.9; // attack 3 speed scale
        let s = sp.decode(&x);
        let t3 = s.attack_target_mps(2);
        assert!((t3[0] - 0.9 * s.target.values[0]).abs() < 1e-12);
        assert_eq!(s.attack_target_mps(0), s.target.values);
    }
}
