//! The PWM motor controller (a buck converter) between pack and motor (docs/model.md §
//! "Controller").
//!
//! The driver demands a **motor** current. The controller delivers the largest current not above
//! the demand that respects four limits: its motor-current rating; its duty cycle (`V_m ≤ V_batt`);
//! the battery-current limit (the breaker's rating by default, as a driver watching the ammeter
//! holds it, or a strategy's current cap); and the pack itself. The battery current then follows
//! from the power balance `V_batt I_batt η = V_m I_m`, so at low motor speed a small battery
//! current buys a large motor current.
//!
//! With [`BatteryCurrentModel::EqualsDemand`] (the paper's simplification, the full-duty case) the
//! battery current equals the motor current and the motor sees the full battery voltage.

use super::battery::{PackState, current_for_power_of, power_at_current_of, terminal_voltage_of};
use super::motor::Motor;
use super::real::{Mask, Real};

/// How the battery current follows from the motor current.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatteryCurrentModel {
    /// `I_batt = V_m I_m / (η V_batt)` (default).
    PowerBalance,
    /// `I_batt = I_m` (paper A's assumption).
    EqualsDemand,
}

/// Controller parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    /// Largest motor current the controller delivers, A.
    pub motor_current_rating_a: f64,
    /// Converter efficiency η (0–1].
    pub efficiency: f64,
    /// Largest battery current the controller draws unless a strategy caps it lower, A.
    pub battery_current_limit_a: f64,
    /// Power-balance or paper mode.
    pub model: BatteryCurrentModel,
    /// Low-voltage cutback: the controller holds the battery current so that the terminal
    /// voltage stays at or above this, V (`None`: no cutback).
    pub undervoltage_limit_v: Option<f64>,
    /// I²t limiter: the controller holds the battery current so that the breaker's modelled heat
    /// stays at or below this fraction of its trip heat (`None`: no limiter).
    pub breaker_heat_limit: Option<f64>,
}

/// What the controller delivers in one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Electrical {
    /// Motor current delivered, A.
    pub motor_current_a: f64,
    /// Motor terminal voltage, V.
    pub motor_voltage_v: f64,
    /// Battery current (discharge positive), A.
    pub battery_current_a: f64,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: f64,
    /// True when a limit held the current below the demand.
    pub limited: bool,
}

/// [`Electrical`] over any [`Real`]: what the controller delivers to each lane.
#[derive(Debug, Clone, Copy)]
pub struct Delivery<R: Real> {
    /// Motor current delivered, A.
    pub motor_current_a: R,
    /// Motor terminal voltage, V.
    pub motor_voltage_v: R,
    /// Battery current (discharge positive), A.
    pub battery_current_a: R,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: R,
    /// True when a limit held the current below the demand.
    pub limited: R::Mask,
}

impl<R: Real> Delivery<R> {
    /// `a` where `m` holds, else `b`, lane by lane.
    #[inline(always)]
    pub fn select(m: R::Mask, a: &Self, b: &Self) -> Self {
        Self {
            motor_current_a: R::select(m, a.motor_current_a, b.motor_current_a),
            motor_voltage_v: R::select(m, a.motor_voltage_v, b.motor_voltage_v),
            battery_current_a: R::select(m, a.battery_current_a, b.battery_current_a),
            battery_voltage_v: R::select(m, a.battery_voltage_v, b.battery_voltage_v),
            limited: (m & a.limited) | (!m & b.limited),
        }
    }

    /// No current: the pack at its open-circuit voltage `ocv_v`, the motor at `motor_voltage_v`.
    #[inline(always)]
    pub fn idle(ocv_v: R, motor_voltage_v: R) -> Self {
        let zero = R::splat(0.0);
        Self {
            motor_current_a: zero,
            motor_voltage_v,
            battery_current_a: zero,
            battery_voltage_v: ocv_v,
            limited: R::Mask::splat(false),
        }
    }
}

impl From<Delivery<f64>> for Electrical {
    #[inline(always)]
    fn from(d: Delivery<f64>) -> Self {
        Electrical {
            motor_current_a: d.motor_current_a,
            motor_voltage_v: d.motor_voltage_v,
            battery_current_a: d.battery_current_a,
            battery_voltage_v: d.battery_voltage_v,
            limited: d.limited,
        }
    }
}

impl Controller {
    /// `current_a`, or less if it would take the terminal voltage at pack state `pack` below the
    /// cutback: the smaller of `current_a` and the battery current the cutback allows.
    /// `f64::INFINITY` gives that current (infinite without a cutback).
    #[inline]
    pub fn cap_for_voltage_a(&self, pack: &PackState, current_a: f64) -> f64 {
        self.cap_for_voltage_of(pack.ocv_v, pack.resistance_ohm, current_a)
    }

    /// [`Controller::cap_for_voltage_a`] over any [`Real`] (the one definition).
    #[inline(always)]
    pub fn cap_for_voltage_of<R: Real>(&self, ocv_v: R, resistance_ohm: R, current_a: R) -> R {
        match self.undervoltage_limit_v {
            None => current_a,
            Some(v) => {
                let zero = R::splat(0.0);
                let limit = R::splat(v);
                let holds = (ocv_v - current_a * resistance_ohm).ge(limit);
                let cut = ((ocv_v - v) / resistance_ohm).max(zero);
                R::select(
                    holds,
                    current_a,
                    R::select(
                        resistance_ohm.gt(zero),
                        cut,
                        R::select(ocv_v.lt(limit), zero, current_a),
                    ),
                )
            }
        }
    }

    /// Delivers current for a demand `demand_a` at motor speed `omega_rad_s`, with the battery
    /// current capped at `battery_cap_a` (already the smaller of this controller's limit and any
    /// strategy cap). `pack` is the pack's state at the current SOC.
    #[inline]
    pub fn deliver(
        &self,
        motor: &Motor,
        pack: &PackState,
        demand_a: f64,
        omega_rad_s: f64,
        battery_cap_a: f64,
    ) -> Electrical {
        self.deliver_of(
            motor,
            pack.ocv_v,
            pack.resistance_ohm,
            demand_a,
            omega_rad_s,
            battery_cap_a,
        )
        .into()
    }

    /// [`Controller::deliver`] over any [`Real`] (the one definition), for a pack of
    /// open-circuit voltage `ocv_v` and resistance `resistance_ohm`.
    #[inline(always)]
    pub fn deliver_of<R: Real>(
        &self,
        motor: &Motor,
        ocv_v: R,
        resistance_ohm: R,
        demand_a: R,
        omega_rad_s: R,
        battery_cap_a: R,
    ) -> Delivery<R> {
        let zero = R::splat(0.0);
        let ke_w = omega_rad_s * motor.back_emf_vs_per_rad;
        let ra = motor.armature_resistance_ohm;
        let r = resistance_ohm;
        let voc = ocv_v;
        // No demand, no current (the general formulas give the same, at more cost).
        let idle = Delivery::idle(voc, ke_w);
        let driven = match self.model {
            BatteryCurrentModel::PowerBalance => {
                let eta = self.efficiency;
                let inv_eta = 1.0 / eta;
                // Duty ≤ 1: at full duty V_m = V_batt and I_batt = I_m / η.
                let i_volt = ((voc - ke_w) / (r * inv_eta + ra)).max(zero);
                // Battery cap → largest terminal power → largest motor power → motor current.
                // Beyond V_oc / 2R more current gives less power: the cap stops there.
                let cap = R::select(
                    (r * 2.0 * battery_cap_a).gt(voc),
                    voc * 0.5 / r,
                    battery_cap_a.max(zero),
                );
                let p_motor_max = power_at_current_of(voc, r, cap) * eta;
                let i_power =
                    p_motor_max * 2.0 / (ke_w + (ke_w * ke_w + p_motor_max * (4.0 * ra)).sqrt());
                let limit = R::splat(self.motor_current_rating_a)
                    .min(i_volt)
                    .min(i_power);
                // Where the battery cap binds, the battery delivers exactly the cap.
                let binds = demand_a.ge(i_power) & limit.eq(i_power);
                let i_m_free = demand_a.min(limit.max(zero));
                let p_batt = (ke_w + i_m_free * ra) * i_m_free * inv_eta;
                let i_b_free = current_for_power_of(voc, r, p_batt);
                let i_m = R::select(binds, i_power, i_m_free);
                let i_b = R::select(binds, cap, i_b_free);
                Delivery {
                    motor_current_a: i_m,
                    motor_voltage_v: ke_w + i_m * ra,
                    battery_current_a: i_b,
                    battery_voltage_v: terminal_voltage_of(voc, r, i_b),
                    limited: i_m.lt(demand_a),
                }
            }
            BatteryCurrentModel::EqualsDemand => {
                let i_volt = ((voc - ke_w) / (r + ra)).max_num(zero);
                let limit = R::splat(self.motor_current_rating_a)
                    .min_num(i_volt)
                    .min_num(battery_cap_a.max_num(zero));
                let i_m = demand_a.max_num(zero).min_num(limit);
                let v_b = terminal_voltage_of(voc, r, i_m);
                Delivery {
                    motor_current_a: i_m,
                    motor_voltage_v: v_b,
                    battery_current_a: i_m,
                    battery_voltage_v: v_b,
                    limited: i_m.lt(demand_a),
                }
            }
        };
        Delivery::select(demand_a.le(zero), &idle, &driven)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::motor::{DcMotor, RPM_TO_RAD_PER_S};

    fn motor() -> Motor {
        let dc = DcMotor::MAXON_RE65_48V;
        let i: Vec<f64> = (0..=30).map(|v| v as f64).collect();
        let n: Vec<f64> = (0..=40).map(|v| v as f64 * 100.0).collect();
        Motor {
            torque_map: dc.torque_map(&i, &n).unwrap(),
            back_emf_vs_per_rad: dc.back_emf_vs_per_rad,
            armature_resistance_ohm: dc.armature_resistance_ohm,
        }
    }

    fn ctrl() -> Controller {
        Controller {
            motor_current_rating_a: 20.0,
            efficiency: 0.95,
            battery_current_limit_a: 5.0,
            model: BatteryCurrentModel::PowerBalance,
            undervoltage_limit_v: None,
            breaker_heat_limit: None,
        }
    }

    const PACK: PackState = PackState {
        ocv_v: 51.3,
        resistance_ohm: 1.5,
    };

    #[test]
    fn the_cutback_current_leaves_the_terminal_voltage_at_its_limit() {
        let mut c = ctrl();
        assert_eq!(c.cap_for_voltage_a(&PACK, f64::INFINITY), f64::INFINITY);
        c.undervoltage_limit_v = Some(42.0);
        let i = c.cap_for_voltage_a(&PACK, f64::INFINITY);
        assert!((PACK.terminal_voltage_v(i) - 42.0).abs() < 1e-12);
        c.undervoltage_limit_v = Some(60.0);
        assert_eq!(c.cap_for_voltage_a(&PACK, f64::INFINITY), 0.0);
    }

    #[test]
    fn power_balance_holds() {
        let m = motor();
        let e = ctrl().deliver(&m, &PACK, 8.0, 1500.0 * RPM_TO_RAD_PER_S, 5.0);
        let p_m = e.motor_voltage_v * e.motor_current_a;
        let p_b = e.battery_voltage_v * e.battery_current_a;
        assert!((p_b * 0.95 - p_m).abs() < 1e-9);
        assert!(e.motor_voltage_v <= e.battery_voltage_v + 1e-12);
    }

    #[test]
    fn battery_cap_binds_exactly() {
        let m = motor();
        let e = ctrl().deliver(&m, &PACK, 20.0, 2500.0 * RPM_TO_RAD_PER_S, 5.0);
        assert!(e.limited);
        assert!((e.battery_current_a - 5.0).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn low_speed_buys_motor_current() {
        let m = motor();
        let e = ctrl().deliver(&m, &PACK, 20.0, 200.0 * RPM_TO_RAD_PER_S, 5.0);
        assert_eq!(e.motor_current_a, 20.0);
        assert!(e.battery_current_a < 5.0);
    }

    #[test]
    fn duty_limit_at_high_speed() {
        let m = motor();
        // Back-EMF close to the pack voltage: full duty caps the current.
        let omega = 0.98 * PACK.ocv_v / m.back_emf_vs_per_rad;
        let e = ctrl().deliver(&m, &PACK, 20.0, omega, 100.0);
        assert!(e.limited);
        assert!((e.motor_voltage_v - e.battery_voltage_v).abs() < 1e-9);
    }
}
