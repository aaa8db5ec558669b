//! A log made ready for the fit: gears, current-sensor offsets, motor current, tractive force
//! and the runs with the drive off.

use super::position::Positions;
use super::{BRAKE_RUN_S, DRIVE_OFF_A, IDLE_READING_A, MIN_SPEED_MPS, Subject};
use crate::model::log::Log;
use crate::model::motor::RPM_TO_RAD_PER_S;
use crate::model::shift::{ShiftInput, ShiftPolicy};

/// A log made ready for the fit: positions, the motor's operating point and the corrected
/// currents at every sample.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The log.
    pub log: Log,
    /// Positions along the road.
    pub pos: Positions,
    /// Gear, 0-based.
    pub gear: Vec<usize>,
    /// Motor current, A (offset removed; from the battery current if not logged).
    pub motor_current_a: Vec<f64>,
    /// Battery current, A (offset removed).
    pub battery_current_a: Vec<f64>,
    /// Tractive force at a drivetrain factor of 1, N.
    pub unit_force_n: Vec<f64>,
    /// True where the drive is off in a run longer than [`BRAKE_RUN_S`].
    pub long_drive_off: Vec<bool>,
    /// Estimated offset of the battery-current sensor, A (subtracted).
    pub battery_offset_a: f64,
    /// Estimated offset of the motor-current sensor, A (subtracted; 0 if not logged).
    pub motor_offset_a: f64,
    /// Road grade sin θ at each sample (for the replay).
    pub sin_grade: Vec<f64>,
}

/// The offset of a current sensor: the median of its readings at rest (|reading| below
/// [`IDLE_READING_A`]); `None` with fewer than 20 such readings.
pub fn sensor_offset_a(readings: &[f64]) -> Option<f64> {
    let mut idle: Vec<f64> = readings
        .iter()
        .copied()
        .filter(|r| r.abs() < IDLE_READING_A)
        .collect();
    if idle.len() < 20 {
        return None;
    }
    idle.sort_by(f64::total_cmp);
    Some(idle[idle.len() / 2])
}

/// Prepares a log: gear (logged, else from the motor speed, else the scenario's shift
/// thresholds), current offsets, motor current, tractive force and the drive-off runs.
pub fn prepare(s: &Subject, log: Log, pos: Positions, sin_grade: Vec<f64>) -> Prepared {
    let car = s.car;
    let n = log.len();
    let rpm_per_mps = &car.gears.rpm_per_mps;
    let gears = rpm_per_mps.len();
    let gear: Vec<usize> = if let Some(g) = &log.gear {
        g.iter().map(|&x| (x as usize - 1).min(gears - 1)).collect()
    } else if let Some(rpm) = &log.motor_rpm {
        let mut last = 0;
        (0..n)
            .map(|i| {
                let v = log.speed_mps[i];
                if v > MIN_SPEED_MPS {
                    let ratio = rpm[i] / v;
                    last = (0..gears)
                        .min_by(|&a, &b| {
                            (rpm_per_mps[a] - ratio)
                                .abs()
                                .total_cmp(&(rpm_per_mps[b] - ratio).abs())
                        })
                        .unwrap_or(0);
                }
                last
            })
            .collect()
    } else {
        let mut g = 0;
        let mut last_shift = f64::NEG_INFINITY;
        (0..n)
            .map(|i| {
                let t = log.time_s[i];
                if t - last_shift >= car.shift_timing.min_interval_s {
                    let p = s.shift.propose(&ShiftInput {
                        gear: g,
                        motor_speed_rpm: log.speed_mps[i] * rpm_per_mps[g],
                        distance_m: pos.distance_m[i].rem_euclid(s.track.length_m),
                    });
                    if p != g {
                        g = p;
                        last_shift = t;
                    }
                }
                g
            })
            .collect()
    };
    let battery_offset_a = sensor_offset_a(&log.battery_current_a).unwrap_or(0.0);
    let battery_current_a: Vec<f64> = log
        .battery_current_a
        .iter()
        .map(|i| i - battery_offset_a)
        .collect();
    let mut soc = s.initial_soc;
    let (motor_current_a, motor_offset_a) = match &log.motor_current_a {
        Some(m) => {
            let off = sensor_offset_a(m).unwrap_or(0.0);
            (m.iter().map(|i| (i - off).max(0.0)).collect(), off)
        }
        None => {
            // From the battery: P_m = η V_b I_b, and V_m I_m = (K_e ω + R_a I_m) I_m = P_m.
            let m = &car.motor;
            let mut out = Vec::with_capacity(n);
            for i in 0..n {
                let ib = battery_current_a[i].max(0.0);
                let pack = car.battery.pack_at(soc);
                let vb = log
                    .battery_voltage_v
                    .as_ref()
                    .map(|v| v[i])
                    .unwrap_or_else(|| pack.terminal_voltage_v(ib));
                let p = car.controller.efficiency * vb * ib;
                let kw = m.back_emf_vs_per_rad
                    * log.speed_mps[i]
                    * rpm_per_mps[gear[i]]
                    * RPM_TO_RAD_PER_S;
                let im = if p > 0.0 {
                    2.0 * p / (kw + (kw * kw + 4.0 * m.armature_resistance_ohm * p).sqrt())
                } else {
                    0.0
                };
                out.push(im);
                if i + 1 < n {
                    let h = log.time_s[i + 1] - log.time_s[i];
                    soc -= ib * h
                        / (3600.0 * car.battery.pack_capacity_ah(car.params.cell_capacity_ah));
                }
            }
            (out, 0.0)
        }
    };
    let unit_force_n: Vec<f64> = (0..n)
        .map(|i| {
            let im = motor_current_a[i];
            if im <= 0.0 {
                return 0.0;
            }
            let rpm = log
                .motor_rpm
                .as_ref()
                .map(|r| r[i])
                .unwrap_or(log.speed_mps[i] * rpm_per_mps[gear[i]]);
            car.motor.torque_nm(im, rpm).max(0.0) * car.gears.force_per_nm[gear[i]]
        })
        .collect();
    // Runs of drive off longer than BRAKE_RUN_S.
    let mut long_drive_off = vec![false; n];
    let mut i = 0;
    while i < n {
        if motor_current_a[i] < DRIVE_OFF_A {
            let mut j = i;
            while j + 1 < n && motor_current_a[j + 1] < DRIVE_OFF_A {
                j += 1;
            }
            let t_end = log.time_s[(j + 1).min(n - 1)];
            let t_start = log.time_s[i.saturating_sub(1)];
            if t_end - t_start > BRAKE_RUN_S {
                long_drive_off[i..=j].iter_mut().for_each(|b| *b = true);
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    Prepared {
        log,
        pos,
        gear,
        motor_current_a,
        battery_current_a,
        unit_force_n,
        long_drive_off,
        battery_offset_a,
        motor_offset_a,
        sin_grade,
    }
}
