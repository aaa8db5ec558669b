//! Thermal circuit breaker: the two-node heating model of `scenarios/data/breaker_5a_trip_curve_representative.csv`.
//!
//! With `k = I / I_rated`: `dθ₁/dt = (a k² − θ₁)/τ₁`, `dθ₂/dt = ((1 − a) k² − θ₂)/τ₂`, and the
//! breaker trips when `θ₁ + θ₂ ≥ k_u²` (k_u is the ultimate trip multiple). Cold start from θ = 0
//! at constant k gives `θ = k²[a(1 − e^{−t/τ₁}) + (1 − a)(1 − e^{−t/τ₂})]`. With k = 0 the same
//! equations cool it, so heat carries between surges and from one attack to the next.
//!
//! The step is exact for a current held constant over the step:
//! `θ₁ ← θ₁ e^{−h/τ₁} + a k² (1 − e^{−h/τ₁})`.

use super::real::Real;

/// What happens when the breaker opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TripAction {
    /// The attack ends as a failure (`BreakerTripped`).
    End,
    /// No drive for the rest of the lap; the car coasts (and may stall).
    Coast,
    /// No drive until the breaker has cooled below the reset fraction; then the driver resets it.
    Reset,
}

/// Breaker parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breaker {
    /// Rated current, A.
    pub rated_current_a: f64,
    /// Ultimate trip multiple k_u (never trips at or below k_u × rated).
    pub ultimate_trip_multiple: f64,
    /// Share `a` of the heating on the fast node.
    pub fast_share: f64,
    /// Time constant of the fast node, s.
    pub fast_time_constant_s: f64,
    /// Time constant of the slow node, s.
    pub slow_time_constant_s: f64,
    /// What a trip does.
    pub on_trip: TripAction,
    /// With `Reset`: the breaker can be reset once θ has fallen below this fraction of the trip
    /// threshold.
    pub reset_heat_fraction: f64,
}

/// Thermal state of one breaker (normalised units of k²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BreakerState {
    /// Fast node θ₁.
    pub fast: f64,
    /// Slow node θ₂.
    pub slow: f64,
}

/// Per-step factors for a fixed step length: the decays `e^{−h/τ}`, their complements and the
/// reciprocals, so that a step only multiplies (the complements are the same subtractions the
/// step made before, done once: the same bits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakerDecay<R = f64> {
    fast: R,
    slow: R,
    /// 1 − `fast`.
    fast_gain: R,
    /// 1 − `slow`.
    slow_gain: R,
    /// 1 − the fast share: the slow node's share of the heating.
    slow_share: R,
    inv_rated: R,
    inv_trip: R,
}

impl BreakerDecay {
    /// The same factors in every lane.
    #[inline(always)]
    pub fn splat<R: Real>(&self) -> BreakerDecay<R> {
        BreakerDecay {
            fast: R::splat(self.fast),
            slow: R::splat(self.slow),
            fast_gain: R::splat(self.fast_gain),
            slow_gain: R::splat(self.slow_gain),
            slow_share: R::splat(self.slow_share),
            inv_rated: R::splat(self.inv_rated),
            inv_trip: R::splat(self.inv_trip),
        }
    }
}

impl<R: Real> BreakerDecay<R> {
    /// Sets lane `i` to `d`.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, d: &BreakerDecay) {
        self.fast.set_lane(i, d.fast);
        self.slow.set_lane(i, d.slow);
        self.fast_gain.set_lane(i, d.fast_gain);
        self.slow_gain.set_lane(i, d.slow_gain);
        self.slow_share.set_lane(i, d.slow_share);
        self.inv_rated.set_lane(i, d.inv_rated);
        self.inv_trip.set_lane(i, d.inv_trip);
    }
}

/// [`Breaker::heat`] over any [`Real`] (the one definition): heats the nodes `fast` and `slow`
/// of breakers whose fast share is `fast_share` with `current_a` held for one step of decay
/// factors `d`; returns the heat as a fraction of the trip threshold.
#[inline(always)]
pub fn heat_of<R: Real>(
    fast_share: R,
    fast: &mut R,
    slow: &mut R,
    current_a: R,
    d: &BreakerDecay<R>,
) -> R {
    let k = current_a * d.inv_rated;
    let k2 = k * k;
    *fast = *fast * d.fast + fast_share * k2 * d.fast_gain;
    *slow = *slow * d.slow + d.slow_share * k2 * d.slow_gain;
    (*fast + *slow) * d.inv_trip
}

impl Breaker {
    /// Decay factors `e^{−h/τ}` for a step of `h_s` seconds.
    pub fn decay(&self, h_s: f64) -> BreakerDecay {
        let fast = (-h_s / self.fast_time_constant_s).exp();
        let slow = (-h_s / self.slow_time_constant_s).exp();
        BreakerDecay {
            fast,
            slow,
            fast_gain: 1.0 - fast,
            slow_gain: 1.0 - slow,
            slow_share: 1.0 - self.fast_share,
            inv_rated: 1.0 / self.rated_current_a,
            inv_trip: 1.0 / self.trip_threshold(),
        }
    }

    /// Cools the breaker with no current for `seconds` (a rest between attacks).
    pub fn cool(&self, st: &mut BreakerState, seconds: f64) {
        st.fast *= (-seconds / self.fast_time_constant_s).exp();
        st.slow *= (-seconds / self.slow_time_constant_s).exp();
    }

    /// Trip threshold θ_trip = k_u².
    #[inline]
    pub fn trip_threshold(&self) -> f64 {
        self.ultimate_trip_multiple * self.ultimate_trip_multiple
    }

    /// Heats (or cools) the breaker with a current `current_a` held for one step whose decay
    /// factors are `d`. Returns the new heat as a fraction of the trip threshold (≥ 1 = trips).
    #[inline]
    pub fn heat(&self, st: &mut BreakerState, current_a: f64, d: &BreakerDecay) -> f64 {
        heat_of(self.fast_share, &mut st.fast, &mut st.slow, current_a, d)
    }

    /// `current_a`, or less if held for one step with decay factors `d` it would take the heat
    /// above `fraction` of the trip threshold: the smaller of `current_a` and the largest current
    /// that leaves the heat at that fraction (0 when even no current leaves it below).
    /// `f64::INFINITY` gives that largest current.
    #[inline]
    pub fn cap_for_heat_a(
        &self,
        st: &BreakerState,
        fraction: f64,
        d: &BreakerDecay,
        current_a: f64,
    ) -> f64 {
        self.cap_for_heat_of(st.fast, st.slow, fraction, d, current_a)
    }

    /// [`Breaker::cap_for_heat_a`] over any [`Real`] (the one definition), for breakers in the
    /// state `fast`, `slow`.
    #[inline(always)]
    pub fn cap_for_heat_of<R: Real>(
        &self,
        fast: R,
        slow: R,
        fraction: f64,
        d: &BreakerDecay,
        current_a: R,
    ) -> R {
        let zero = R::splat(0.0);
        let room = R::splat(fraction / d.inv_trip) - fast * d.fast - slow * d.slow;
        let per_k2 = self.fast_share * d.fast_gain + d.slow_share * d.slow_gain;
        let k = current_a * d.inv_rated;
        let fits = (k * k * per_k2).le(room);
        let largest = (room / per_k2).sqrt() / d.inv_rated;
        R::select(room.le(zero), zero, R::select(fits, current_a, largest))
    }

    /// Heat as a fraction of the trip threshold.
    #[inline]
    pub fn heat_fraction(&self, st: &BreakerState) -> f64 {
        (st.fast + st.slow) / self.trip_threshold()
    }

    /// Closed-form time to trip from cold at a constant current, s (`f64::INFINITY` if it never
    /// trips). Solved by bisection on the cold-start curve; used by `evlap check` and the tests.
    pub fn cold_trip_time_s(&self, current_a: f64) -> f64 {
        let k2 = (current_a / self.rated_current_a).powi(2);
        let theta = |t: f64| {
            k2 * (self.fast_share * (1.0 - (-t / self.fast_time_constant_s).exp())
                + (1.0 - self.fast_share) * (1.0 - (-t / self.slow_time_constant_s).exp()))
        };
        let target = self.trip_threshold();
        if k2 <= target {
            return f64::INFINITY;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        while theta(hi) < target {
            hi *= 2.0;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if theta(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn representative() -> Breaker {
        Breaker {
            rated_current_a: 5.0,
            ultimate_trip_multiple: 1.2,
            fast_share: 0.7,
            fast_time_constant_s: 20.0,
            slow_time_constant_s: 600.0,
            on_trip: TripAction::End,
            reset_heat_fraction: 0.7,
        }
    }

    #[test]
    fn the_current_for_a_heat_leaves_exactly_that_heat_after_one_step() {
        let b = representative();
        let d = b.decay(0.05);
        for (fast, slow) in [(0.0, 0.0), (0.5, 0.2), (0.9, 0.2)] {
            let st = BreakerState { fast, slow };
            let i = b.cap_for_heat_a(&st, 0.8, &d, f64::INFINITY);
            let mut hot = st;
            assert!((b.heat(&mut hot, i, &d) - 0.8).abs() < 1e-12);
            let mut hotter = st;
            assert!(b.heat(&mut hotter, i * 1.001, &d) > 0.8);
        }
        // Already above the limit even with no current: none.
        let st = BreakerState {
            fast: 1.2,
            slow: 0.3,
        };
        assert_eq!(b.cap_for_heat_a(&st, 0.8, &d, f64::INFINITY), 0.0);
    }

    #[test]
    fn closed_form_reproduces_the_data_file() {
        // Rows of breaker_5a_trip_curve_representative.csv.
        let b = representative();
        for &(k, t) in &[
            (1.25, 805.2),
            (1.45, 56.3),
            (2.0, 14.0),
            (4.0, 2.71),
            (10.0, 0.41),
        ] {
            let got = b.cold_trip_time_s(k * 5.0);
            assert!((got - t).abs() / t < 0.01, "k = {k}: {got} s vs {t} s");
        }
        assert!(b.cold_trip_time_s(1.2 * 5.0).is_infinite());
    }
}
