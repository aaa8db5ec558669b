//! The driver: a PID controller on the speed error that demands a motor current (paper A, eq. 12).
//!
//! `u = K_p e + K_i ∫e dt − K_d dv/dt`, clamped to `[0, I_max]`. The derivative acts on the
//! measured speed rather than on the error, so a step in the target table does not kick the
//! demand. Anti-windup by conditional integration: the integral does not grow while the demand
//! is saturated — by the clamp or by any limit of the controller — in the direction of the error.

use super::real::Real;

/// PID gains and output clamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    /// Proportional gain, A per m/s of speed error.
    pub kp_a_per_mps: f64,
    /// Integral gain, A per m of accumulated speed error (A per (m/s)·s).
    pub ki_a_per_m: f64,
    /// Derivative gain, A per m/s² of acceleration.
    pub kd_a_per_mps2: f64,
    /// Largest current the driver demands, A.
    pub max_current_a: f64,
}

/// Controller memory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidState {
    /// ∫ e dt, m.
    pub integral_m: f64,
    /// Speed at the previous step, m/s (for the derivative).
    pub prev_speed_mps: f64,
}

impl Pid {
    /// Current demand, A, for target `target_mps` at speed `speed_mps`, for a step of `dt_s`
    /// (`inv_dt` = 1 / `dt_s`). `held_back` is true when the controller delivered less than the
    /// previous demand (a limit is binding).
    #[inline]
    pub fn demand_a(
        &self,
        st: &mut PidState,
        target_mps: f64,
        speed_mps: f64,
        inv_dt: f64,
        dt_s: f64,
        held_back: bool,
    ) -> f64 {
        self.demand_of(
            &mut st.integral_m,
            &mut st.prev_speed_mps,
            target_mps,
            speed_mps,
            inv_dt,
            dt_s,
            held_back,
        )
    }

    /// [`Pid::demand_a`] over any [`Real`] (the one definition; the memory is `integral_m` and
    /// `prev_speed_mps`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn demand_of<R: Real>(
        &self,
        integral_m: &mut R,
        prev_speed_mps: &mut R,
        target_mps: R,
        speed_mps: R,
        inv_dt: f64,
        dt_s: f64,
        held_back: R::Mask,
    ) -> R {
        let zero = R::splat(0.0);
        let e = target_mps - speed_mps;
        let accel = (speed_mps - *prev_speed_mps) * inv_dt;
        *prev_speed_mps = speed_mps;
        let base = e * self.kp_a_per_mps - accel * self.kd_a_per_mps2;
        let trial = (*integral_m + e * dt_s) * self.ki_a_per_m;
        let u = base + trial;
        let max_current = R::splat(self.max_current_a);
        let saturated_high = (u.gt(max_current) | held_back) & e.gt(zero);
        let saturated_low = u.lt(zero) & e.lt(zero);
        *integral_m = R::select(
            saturated_high | saturated_low,
            *integral_m,
            *integral_m + e * dt_s,
        );
        (base + *integral_m * self.ki_a_per_m)
            .max(zero)
            .min(max_current)
    }
}
