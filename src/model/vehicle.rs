//! Longitudinal vehicle dynamics (docs/model.md § "Vehicle"): road-load forces and the
//! equation of motion.
//!
//! `m_eff a = F_t − F_aero − F_roll − F_grade − F_brake`, with
//! `F_aero = ½ ρ C_d A (v − v_wind)² sign(v − v_wind)`, `F_roll = C_rr m g cos θ`,
//! `F_grade = m g sin θ` and `m_eff = m + J_eq / r_w²`.

use super::real::Real;

/// Air and gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    /// Air density, kg/m³.
    pub air_density_kgpm3: f64,
    /// Gravitational acceleration, m/s².
    pub gravity_mps2: f64,
    /// Wind speed along the direction of travel, m/s: positive is a tail wind (it moves with the
    /// car), negative a head wind. The relative air speed is `v − v_wind`.
    pub wind_speed_mps: f64,
}

/// The parameters of a car that a sensitivity study may vary from lane to lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Total mass with driver, kg.
    pub mass_kg: f64,
    /// Rolling-resistance coefficient, dimensionless.
    pub rolling_resistance: f64,
    /// Drag area C_d·A, m².
    pub drag_area_m2: f64,
    /// Cell capacity, A·h (the pack's capacity is this times the strings in parallel).
    pub cell_capacity_ah: f64,
}

/// Fixed geometry and inertia of the car.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Rolling radius of the driven wheel, m.
    pub wheel_radius_m: f64,
    /// Equivalent rotating inertia of wheels and drivetrain referred to the wheel axle, kg·m².
    pub rotating_inertia_kgm2: f64,
}

/// The resistive forces acting on the car at one instant, N (positive opposes forward motion).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RoadLoad {
    /// Aerodynamic drag, N.
    pub aero_n: f64,
    /// Rolling resistance (magnitude; it acts only while the car moves), N.
    pub rolling_n: f64,
    /// Grade force `m g sin θ`, N (negative downhill).
    pub grade_n: f64,
}

impl Body {
    /// Effective (translational + rotating) mass, kg.
    #[inline]
    pub fn effective_mass_kg(&self, mass_kg: f64) -> f64 {
        mass_kg + self.rotating_inertia_kgm2 / (self.wheel_radius_m * self.wheel_radius_m)
    }
}

/// The road-load coefficients of one car, computed once so that a step only multiplies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadLoadCoefficients {
    /// ½ ρ C_d A, N/(m/s)².
    pub aero_n_per_mps2: f64,
    /// C_rr m g, N (times cos θ).
    pub rolling_n: f64,
    /// m g, N (times sin θ).
    pub weight_n: f64,
    /// Wind speed along the direction of travel, m/s.
    pub wind_speed_mps: f64,
}

impl RoadLoadCoefficients {
    /// Coefficients for a car in an environment.
    pub fn new(env: &Environment, p: &VehicleParams) -> Self {
        Self {
            aero_n_per_mps2: 0.5 * env.air_density_kgpm3 * p.drag_area_m2,
            rolling_n: p.rolling_resistance * p.mass_kg * env.gravity_mps2,
            weight_n: p.mass_kg * env.gravity_mps2,
            wind_speed_mps: env.wind_speed_mps,
        }
    }

    /// Road-load forces at speed `speed_mps` on a grade with the given sine and cosine.
    #[inline]
    pub fn at(&self, speed_mps: f64, sin_grade: f64, cos_grade: f64) -> RoadLoad {
        let (aero_n, rolling_n, grade_n) = road_load_of(
            self.aero_n_per_mps2,
            self.rolling_n,
            self.weight_n,
            self.wind_speed_mps,
            speed_mps,
            sin_grade,
            cos_grade,
        );
        RoadLoad {
            aero_n,
            rolling_n,
            grade_n,
        }
    }
}

/// [`RoadLoadCoefficients::at`] over any [`Real`] (the one definition), from the coefficients'
/// fields: returns (aero, rolling, grade), N.
#[inline(always)]
pub fn road_load_of<R: Real>(
    aero_n_per_mps2: R,
    rolling_n: R,
    weight_n: R,
    wind_speed_mps: R,
    speed_mps: R,
    sin_grade: R,
    cos_grade: R,
) -> (R, R, R) {
    let rel = speed_mps - wind_speed_mps;
    (
        aero_n_per_mps2 * rel * rel.abs(),
        rolling_n * cos_grade,
        weight_n * sin_grade,
    )
}

/// Road-load forces at speed `speed_mps` on a grade with the given sine and cosine.
#[inline]
pub fn road_load(
    env: &Environment,
    p: &VehicleParams,
    speed_mps: f64,
    sin_grade: f64,
    cos_grade: f64,
) -> RoadLoad {
    RoadLoadCoefficients::new(env, p).at(speed_mps, sin_grade, cos_grade)
}

/// Acceleration, m/s², from the tractive force `tractive_n`, the brake force `brake_n` (≥ 0) and
/// the road load, for an effective mass of `1 / inv_m_eff_kg`. The car never rolls backwards: at
/// rest it stays at rest unless the net drive overcomes static rolling resistance (brakes hold it
/// on a climb it cannot take).
#[inline]
pub fn acceleration_mps2(
    inv_m_eff_kg: f64,
    speed_mps: f64,
    tractive_n: f64,
    brake_n: f64,
    load: &RoadLoad,
) -> f64 {
    acceleration_of(
        inv_m_eff_kg,
        speed_mps,
        tractive_n,
        brake_n,
        (load.aero_n, load.rolling_n, load.grade_n),
    )
}

/// [`acceleration_mps2`] over any [`Real`] (the one definition); `load` is (aero, rolling,
/// grade), N.
#[inline(always)]
pub fn acceleration_of<R: Real>(
    inv_m_eff_kg: R,
    speed_mps: R,
    tractive_n: R,
    brake_n: R,
    load: (R, R, R),
) -> R {
    let (aero_n, rolling_n, grade_n) = load;
    let zero = R::splat(0.0);
    let net = tractive_n - aero_n - grade_n - rolling_n - brake_n;
    // At rest: rolling resistance and brakes are static and can only hold the car.
    R::select(speed_mps.gt(zero) | net.gt(zero), net * inv_m_eff_kg, zero)
}

/// One step of the constant-acceleration integrator: the forces are held over the step, so
/// `v₁ = v₀ + a h` and `x₁ = x₀ + ½ (v₀ + v₁) h`. For a step with constant force `F`, `F Δx` equals
/// `½ m (v₁² − v₀²)` exactly, which makes the lap's work–energy balance close to round-off.
/// When the speed would cross zero the car stops within the step: returns `(Δx, v₁, h_moving)`.
#[inline]
pub fn integrate(speed_mps: f64, accel_mps2: f64, h_s: f64) -> (f64, f64, f64) {
    integrate_of(speed_mps, accel_mps2, h_s)
}

/// [`integrate`] over any [`Real`] (the one definition).
#[inline(always)]
pub fn integrate_of<R: Real>(speed_mps: R, accel_mps2: R, h_s: R) -> (R, R, R) {
    let zero = R::splat(0.0);
    let v1 = speed_mps + accel_mps2 * h_s;
    let moving = v1.ge(zero);
    // a < 0: stops after t* = v₀ / |a|, having travelled v₀² / (2 |a|).
    let t_stop = speed_mps / -accel_mps2;
    (
        R::select(
            moving,
            (speed_mps + v1) * 0.5 * h_s,
            speed_mps * 0.5 * t_stop,
        ),
        R::select(moving, v1, zero),
        R::select(moving, h_s, t_stop),
    )
}

/// Time, s, to travel `distance_m` from speed `speed_mps` at constant acceleration `accel_mps2`
/// (the first root of `v t + ½ a t² = d`). Used to place the finish line inside a step.
#[inline]
pub fn time_to_cover_s(speed_mps: f64, accel_mps2: f64, distance_m: f64) -> f64 {
    time_to_cover_of(speed_mps, accel_mps2, distance_m)
}

/// [`time_to_cover_s`] over any [`Real`] (the one definition).
#[inline(always)]
pub fn time_to_cover_of<R: Real>(speed_mps: R, accel_mps2: R, distance_m: R) -> R {
    let zero = R::splat(0.0);
    let disc = speed_mps * speed_mps + accel_mps2 * 2.0 * distance_m;
    // Stable form of (−v + √disc) / a that also holds for a → 0.
    R::select(
        distance_m.le(zero),
        zero,
        distance_m * 2.0 / (speed_mps + disc.max_num(zero).sqrt()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finish_time_matches_kinematics() {
        for &(v, a, d) in &[(10.0, 0.5, 0.3), (5.0, -2.0, 1.0), (3.0, 0.0, 0.6)] {
            let t = time_to_cover_s(v, a, d);
            assert!((v * t + 0.5 * a * t * t - d).abs() < 1e-12);
        }
    }

    #[test]
    fn stops_inside_step() {
        let (dx, v1, h) = integrate(1.0, -4.0, 0.5);
        assert_eq!(v1, 0.0);
        assert!((h - 0.25).abs() < 1e-15);
        assert!((dx - 0.125).abs() < 1e-15);
    }
}
