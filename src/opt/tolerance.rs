//! Tolerance bands of a target-speed plan: what a lap loses or gains when the driver holds
//! the target 1 km/h too low or too high over one stretch of the track.
//!
//! Measured, not estimated: the lap is simulated again from the same start with the target
//! lowered (raised) by `delta_mps` on `[from_m, to_m)` only, and compared with the lap on the
//! plan. The driver model, the cornering envelope (which still caps the raised target), the
//! current caps and the breaker all act as in the plan, so a stretch where the car is held by a
//! corner or by the current cap shows (almost) no change.

use rayon::prelude::*;

use crate::model::Car;
use crate::model::shift::ShiftInput;
use crate::model::track::Track;
use crate::model::vehicle::VehicleParams;
use crate::sim::lap::{LapSummary, lap_summary};
use crate::sim::{Kernel, LapStart, LapStatus, LapStrategy};

/// The stretch of track a card row stands for.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stretch {
    /// The row's distance from the line, m.
    pub mark_m: f64,
    /// Start of its stretch, m (halfway from the previous row; 0 for the first).
    pub from_m: f64,
    /// End of its stretch, m (halfway to the next row; the lap length for the last).
    pub to_m: f64,
}

/// The stretches of rows at `marks_m` (sorted) on a lap of `lap_m`: each row owns the track
/// from halfway to the previous row to halfway to the next.
pub fn stretches(marks_m: &[f64], lap_m: f64) -> Vec<Stretch> {
    marks_m
        .iter()
        .enumerate()
        .map(|(i, &m)| Stretch {
            mark_m: m,
            from_m: if i == 0 {
                0.0
            } else {
                0.5 * (marks_m[i - 1] + m)
            },
            to_m: marks_m.get(i + 1).map_or(lap_m, |n| 0.5 * (m + n)),
        })
        .collect()
}

/// A plan's target raised by `delta_mps` on `[from_m, to_m)` (negative: lowered; never below 0).
pub struct Nudged<'a, L> {
    /// The plan.
    pub base: &'a L,
    /// Start of the stretch, m.
    pub from_m: f64,
    /// End of the stretch, m.
    pub to_m: f64,
    /// Change of the target, m/s.
    pub delta_mps: f64,
}

impl<L> Nudged<'_, L> {
    /// The plan's target `v`, m/s, at `distance_m` with the nudge applied.
    #[inline]
    fn nudge(&self, v: f64, distance_m: f64) -> f64 {
        if distance_m >= self.from_m && distance_m < self.to_m {
            (v + self.delta_mps).max(0.0)
        } else {
            v
        }
    }
}

impl<L: LapStrategy> LapStrategy for Nudged<'_, L> {
    #[inline]
    fn target_speed_mps(&self, distance_m: f64) -> f64 {
        self.nudge(self.base.target_speed_mps(distance_m), distance_m)
    }
    #[inline]
    fn battery_current_cap_a(&self, distance_m: f64) -> Option<f64> {
        self.base.battery_current_cap_a(distance_m)
    }
    #[inline]
    fn target_speed_from(&self, hint: usize, distance_m: f64) -> (f64, usize) {
        let (v, i) = self.base.target_speed_from(hint, distance_m);
        (self.nudge(v, distance_m), i)
    }
    #[inline]
    fn battery_current_cap_from(&self, hint: usize, distance_m: f64) -> (Option<f64>, usize) {
        self.base.battery_current_cap_from(hint, distance_m)
    }
    #[inline]
    fn propose_gear(&self, input: &ShiftInput) -> usize {
        self.base.propose_gear(input)
    }
}

/// What one nudge did to the lap, against the lap on the plan.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Nudge {
    /// Lap time change, s (positive: slower).
    pub lap_time_change_s: f64,
    /// Battery energy change, W·h (positive: more drawn).
    pub energy_change_wh: f64,
    /// Change of the SOC at the end of the lap.
    pub soc_end_change: f64,
    /// Peak breaker heat of the nudged lap (fraction of trip).
    pub max_breaker_heat: f64,
    /// How the nudged lap ended.
    pub status: LapStatus,
}

impl Nudge {
    fn between(plan: &LapSummary, nudged: &LapSummary) -> Self {
        Self {
            lap_time_change_s: nudged.lap_time_s - plan.lap_time_s,
            energy_change_wh: nudged.energy_wh - plan.energy_wh,
            soc_end_change: nudged.soc_end - plan.soc_end,
            max_breaker_heat: nudged.max_breaker_heat,
            status: nudged.status,
        }
    }
}

/// The tolerance band of one stretch.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tolerance {
    /// The stretch.
    pub stretch: Stretch,
    /// Target lowered by the nudge.
    pub slow: Nudge,
    /// Target raised by the nudge.
    pub fast: Nudge,
}

/// The lap on the plan and the tolerance band of every stretch, for a change of the target by
/// `delta_mps` (both directions). The laps run in parallel.
#[allow(clippy::too_many_arguments)]
pub fn tolerances<L: LapStrategy + Sync>(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    params: &VehicleParams,
    plan: &L,
    start: &LapStart,
    stretches: &[Stretch],
    delta_mps: f64,
) -> (LapSummary, Vec<Tolerance>) {
    let (on_plan, _) = lap_summary(car, track, kernel, params, plan, start);
    let bands = stretches
        .par_iter()
        .map(|st| {
            let run = |delta: f64| {
                let nudged = Nudged {
                    base: plan,
                    from_m: st.from_m,
                    to_m: st.to_m,
                    delta_mps: delta,
                };
                lap_summary(car, track, kernel, params, &nudged, start).0
            };
            Tolerance {
                stretch: *st,
                slow: Nudge::between(&on_plan, &run(-delta_mps)),
                fast: Nudge::between(&on_plan, &run(delta_mps)),
            }
        })
        .collect();
    (on_plan, bands)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretches_tile_the_lap() {
        let s = stretches(&[0.0, 500.0, 710.0, 1000.0], 1200.0);
        assert_eq!(s[0].from_m, 0.0);
        assert_eq!(s[0].to_m, 250.0);
        assert_eq!(s[1].from_m, 250.0);
        assert_eq!(s[2].from_m, 605.0);
        assert_eq!(s[3].to_m, 1200.0);
        assert!(s.windows(2).all(|w| w[0].to_m == w[1].from_m));
    }
}
