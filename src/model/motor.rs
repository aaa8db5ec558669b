//! The electric machine: a torque map and the electrical constants the controller needs.
//!
//! The map gives motor torque (N·m) from the motor current the controller delivers (A) and the
//! motor speed (rpm), bilinear and clamped at its edges (paper A §2.2.1). The shipped map is
//! generated from the documented DC-motor model [`DcMotor`]; a measured map in the same CSV
//! layout can replace it. The electrical side, `V_m = K_e ω + R_a I_m`, uses the constants of the
//! same motor.

use super::lookup::Piece2;
use super::table::{Table2, TableError};

/// Motor speed in rad/s from rpm.
pub const RPM_TO_RAD_PER_S: f64 = std::f64::consts::PI / 30.0;

/// Torque map and electrical constants of the motor.
#[derive(Debug, Clone, PartialEq)]
pub struct Motor {
    /// Torque (N·m) by motor current (A, first axis) and motor speed (rpm, second axis).
    pub torque_map: Table2,
    /// Back-EMF constant K_e, V·s/rad.
    pub back_emf_vs_per_rad: f64,
    /// Armature (terminal) resistance R_a, Ω.
    pub armature_resistance_ohm: f64,
}

impl Motor {
    /// Torque, N·m, at motor current `current_a` and speed `rpm`.
    #[inline]
    pub fn torque_nm(&self, current_a: f64, rpm: f64) -> f64 {
        self.torque_map.eval(current_a, rpm)
    }

    /// [`Motor::torque_nm`], trying the map cell `hint` (current segment, speed segment) first;
    /// returns the torque and the cell found, the next hint. The torque equals `torque_nm`'s bit
    /// for bit whatever the hint ([`Table2::eval_near`]).
    #[inline(always)]
    pub fn torque_near_nm(
        &self,
        hint: (usize, usize),
        current_a: f64,
        rpm: f64,
    ) -> (f64, (usize, usize)) {
        self.torque_map.eval_near(hint, current_a, rpm)
    }

    /// [`Motor::torque_near_nm`] as the [`Piece2`] of the map cell found, for a lane's cache
    /// ([`super::lookup::Cached2`]); returns it and the cell.
    #[inline(always)]
    pub fn torque_piece_near(
        &self,
        hint: (usize, usize),
        current_a: f64,
        rpm: f64,
    ) -> (Piece2, (usize, usize)) {
        self.torque_map.piece_near(hint, current_a, rpm)
    }

    /// Terminal voltage, V, at current `current_a` and speed `omega_rad_s`.
    #[inline]
    pub fn voltage_v(&self, current_a: f64, omega_rad_s: f64) -> f64 {
        self.back_emf_vs_per_rad * omega_rad_s + self.armature_resistance_ohm * current_a
    }
}

/// Steady-state brushed DC motor: `T = K_t (I − I₀) − b ω`, `V = K_e ω + R_a I`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DcMotor {
    /// Torque constant K_t, N·m/A.
    pub torque_constant_nm_per_a: f64,
    /// Back-EMF constant K_e, V·s/rad.
    pub back_emf_vs_per_rad: f64,
    /// Terminal resistance R_a, Ω.
    pub armature_resistance_ohm: f64,
    /// No-load current I₀, A (lumps the motor's friction torque K_t I₀).
    pub no_load_current_a: f64,
    /// Viscous friction b, N·m·s/rad.
    pub viscous_friction_nms_per_rad: f64,
}

impl DcMotor {
    /// The maxon RE 65 ⌀65 mm, 48 V, 250 W (maxon datasheet; docs/model.md § "Motor"): the
    /// stand-in for the paper's Tokushudenso motor, whose curves are not public.
    pub const MAXON_RE65_48V: DcMotor = DcMotor {
        torque_constant_nm_per_a: 0.123,
        back_emf_vs_per_rad: 0.1227,
        armature_resistance_ohm: 0.365,
        no_load_current_a: 0.289,
        viscous_friction_nms_per_rad: 0.0,
    };

    /// Shaft torque, N·m, at current `current_a` and speed `omega_rad_s`. Negative below the
    /// friction current; the hub's freewheel keeps that from braking the car.
    pub fn torque_nm(&self, current_a: f64, omega_rad_s: f64) -> f64 {
        self.torque_constant_nm_per_a * (current_a - self.no_load_current_a)
            - self.viscous_friction_nms_per_rad * omega_rad_s
    }

    /// The torque map on the given current (A) and speed (rpm) axes.
    pub fn torque_map(&self, currents_a: &[f64], speeds_rpm: &[f64]) -> Result<Table2, TableError> {
        let mut values = Vec::with_capacity(currents_a.len() * speeds_rpm.len());
        for &i in currents_a {
            for &n in speeds_rpm {
                values.push(self.torque_nm(i, n * RPM_TO_RAD_PER_S));
            }
        }
        Table2::new(
            "current_a",
            currents_a.to_vec(),
            "speed_rpm",
            speeds_rpm.to_vec(),
            values,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_map_equals_model_everywhere_above_friction() {
        let m = DcMotor::MAXON_RE65_48V;
        let currents: Vec<f64> = (0..=30).map(|i| i as f64).collect();
        let rpms: Vec<f64> = (0..=45).map(|i| i as f64 * 100.0).collect();
        let map = m.torque_map(&currents, &rpms).unwrap();
        // The model is linear in I and ω, so bilinear interpolation is exact between nodes too.
        for &(i, n) in &[(3.3, 1234.0), (17.9, 2999.0), (25.0, 10.0)] {
            let want = m.torque_nm(i, n * RPM_TO_RAD_PER_S);
            assert!((map.eval(i, n) - want).abs() < 1e-12);
        }
    }
}
