//! The driver's actions of one simulated lap: the lap split into stretches by what holds the car
//! there, and the shift points.
//!
//! Each step of the trace gets a label from what the simulation did there:
//!
//! - **brake**: the brakes act (the car is above the cornering envelope);
//! - **coast**: no battery current (at most [`COAST_A`]) and no braking;
//! - **hold the current**: the controller delivers less motor current than the driver's PID asks
//!   for, because the strategy's current cap or a controller limiter (low voltage, the breaker's
//!   I²t) binds: the driver keeps the ammeter at the figure;
//! - **hold a speed**: current flows and nothing limits it: the PID tracks its target.
//!
//! Consecutive steps with one label form a stretch as long as the stretch keeps its promise:
//! a held speed stays within ±[`HOLD_SPEED_BAND_KMH`]/2 of the middle of its range (so a "hold
//! 62 km/h" row never has the car off 62 by more than that), a held current within
//! ±[`HOLD_CURRENT_BAND_A`]/2 (steps of another label may be lower, as while the hub shifts or
//! the PID eases off, never higher), a coast at 0 A; a braking stretch takes any short piece (it says where the braking ends and at what speed). A
//! held current whose figure steps one way along a straight line (the cap profile is linear
//! between its knots) is one row, "current 5.8 → 3.5 A". **Merge rule**: a stretch shorter than [`MIN_STRETCH_M`] (a driver
//! cannot act on less) joins its longer neighbour if the joined stretch still keeps the
//! neighbour's promise, else the other neighbour's; if it fits neither it stays, so that no row
//! says what the car does not do. Shifts do not split stretches: every change of gear is kept,
//! and changes in one direction closer together than [`SHIFT_GROUP_M`] are one row ("5→1").

mod changes;
mod places;
mod stretch;

pub use changes::{Change, changes};
pub use places::{nearest_corner, place, short_place};
use stretch::{Label, end_m, ramps, runs};

use crate::model::track::Corner;
use crate::sim::lap::Trace;

/// Battery current at or below which the car coasts, A.
pub const COAST_A: f64 = 0.05;
/// Motor current short of the demand at which the controller limits, A.
pub const LIMITED_A: f64 = 1e-3;
/// Width of the speed range of a "hold a speed" stretch, km/h (±1.5 about its middle: with the
/// figure printed to the km/h, the car is within ±2 km/h of the printed figure).
pub const HOLD_SPEED_BAND_KMH: f64 = 3.0;
/// Width of the current range of a "hold the current" stretch, A (±0.25 about its middle).
pub const HOLD_CURRENT_BAND_A: f64 = 0.5;
/// Shortest stretch a driver acts on, m: about 3 s at 60 km/h.
pub const MIN_STRETCH_M: f64 = 50.0;
/// Gear changes in one direction closer together than this are one shift row, m.
pub const SHIFT_GROUP_M: f64 = 30.0;

/// What the driver does on a stretch or at a point.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Action {
    /// Hold this speed (km/h): the target binds.
    HoldSpeed {
        /// The speed, km/h (the middle of the car's range over the stretch).
        speed_kmh: f64,
    },
    /// Hold the ammeter at this battery current (A), or ease it from one figure to another
    /// along the stretch: the cap or a limiter binds.
    HoldCurrent {
        /// The battery current at the start, A (of a constant hold: the middle of its range).
        current_a: f64,
        /// The battery current at the end, A (equal to `current_a` for a constant hold).
        to_a: f64,
    },
    /// Coast: no current.
    Coast,
    /// Brake to this speed (km/h) by the end of the stretch.
    Brake {
        /// The speed at the end of the braking, km/h.
        to_kmh: f64,
    },
    /// Shift from one gear to another (1-based), through every gear between.
    Shift {
        /// Gear before.
        from: u32,
        /// Gear after.
        to: u32,
    },
}

impl Action {
    /// The action in a driver's words.
    pub fn words(&self) -> String {
        match *self {
            Action::HoldSpeed { speed_kmh } => format!("hold {speed_kmh:.0} km/h"),
            Action::HoldCurrent { current_a, to_a } if (to_a - current_a).abs() < 0.05 => {
                format!("hold {current_a:.1} A")
            }
            Action::HoldCurrent { current_a, to_a } => {
                format!("hold {current_a:.1}→{to_a:.1} A")
            }
            Action::Coast => "coast".into(),
            Action::Brake { to_kmh } => format!("brake to {to_kmh:.0} km/h"),
            Action::Shift { from, to } => format!("shift {from}→{to}"),
        }
    }
}

/// One row of the driver's list.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ActionRow {
    /// Where it starts, m from the line.
    pub start_m: f64,
    /// Where it ends, m (for a shift row, its last gear change).
    pub end_m: f64,
    /// Trace steps `[first, last)` it covers.
    pub steps: (usize, usize),
    /// What to do.
    pub action: Action,
    /// Where, in words: the corner it is in, or how far before or after the nearest one.
    pub place: String,
    /// The same in short (`T8 −14`: 14 m before T8).
    pub short_place: String,
    /// The car's speed at the start and at the end, km/h.
    pub speed_kmh: (f64, f64),
    /// The car's lowest and highest speed over it, km/h.
    pub speed_range_kmh: (f64, f64),
    /// The gear at the start and at the end.
    pub gear: (u32, u32),
}

/// The gear changes of the trace grouped into shift rows.
fn shifts(tr: &Trace, corners: &[Corner], lap_m: f64) -> Vec<ActionRow> {
    let mut out: Vec<ActionRow> = Vec::new();
    for i in 1..tr.len() {
        let (g0, g1) = (tr.gear[i - 1], tr.gear[i]);
        if g0 == g1 {
            continue;
        }
        let d = tr.distance_m[i];
        let v = tr.speed_mps[i] * 3.6;
        match out.last_mut() {
            Some(r) if d - r.end_m < SHIFT_GROUP_M && (g1 > g0) == (r.gear.1 > r.gear.0) => {
                r.end_m = d;
                r.steps.1 = i + 1;
                r.gear.1 = g1;
                r.speed_kmh.1 = v;
                r.speed_range_kmh = (r.speed_range_kmh.0.min(v), r.speed_range_kmh.1.max(v));
                if let Action::Shift { to, .. } = &mut r.action {
                    *to = g1;
                }
            }
            _ => out.push(ActionRow {
                start_m: d,
                end_m: d,
                steps: (i, i + 1),
                action: Action::Shift { from: g0, to: g1 },
                place: place(corners, lap_m, d),
                short_place: short_place(corners, lap_m, d),
                speed_kmh: (v, v),
                speed_range_kmh: (v, v),
                gear: (g0, g1),
            }),
        }
    }
    out
}

/// The driver's list of one simulated lap: stretches and shift rows, by distance (a shift row
/// comes before the stretch that starts at the same point).
pub fn actions(tr: &Trace, corners: &[Corner], lap_m: f64) -> Vec<ActionRow> {
    if tr.is_empty() {
        return Vec::new();
    }
    let mut rows: Vec<ActionRow> = ramps(tr, runs(tr))
        .into_iter()
        .map(|r| {
            let (a, b) = (r.first, r.last);
            let v_end = tr.speed_mps[b - 1] * 3.6;
            let action = match r.label {
                Label::Speed => Action::HoldSpeed {
                    speed_kmh: 0.5 * (r.speed.0 + r.speed.1),
                },
                Label::Current => {
                    let (c0, c1) = r.ramp.unwrap_or({
                        let c = 0.5 * (r.current.0 + r.current.1);
                        (c, c)
                    });
                    Action::HoldCurrent {
                        current_a: c0,
                        to_a: c1,
                    }
                }
                Label::Coast => Action::Coast,
                Label::Brake => Action::Brake { to_kmh: v_end },
            };
            ActionRow {
                start_m: tr.distance_m[a],
                end_m: end_m(tr, b),
                steps: (a, b),
                action,
                place: place(corners, lap_m, tr.distance_m[a]),
                short_place: short_place(corners, lap_m, tr.distance_m[a]),
                speed_kmh: (tr.speed_mps[a] * 3.6, v_end),
                speed_range_kmh: r.speed,
                gear: (tr.gear[a], tr.gear[b - 1]),
            }
        })
        .collect();
    rows.extend(shifts(tr, corners, lap_m));
    rows.sort_by(|x, y| {
        x.start_m.total_cmp(&y.start_m).then_with(|| {
            let shift = |r: &ActionRow| !matches!(r.action, Action::Shift { .. });
            shift(x).cmp(&shift(y))
        })
    });
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step of a synthetic trace every metre.
    #[derive(Clone, Copy)]
    struct S {
        v_kmh: f64,
        demand_a: f64,
        motor_a: f64,
        battery_a: f64,
        brake_n: f64,
        gear: u32,
    }

    fn trace(steps: &[S]) -> Trace {
        let mut tr = Trace::default();
        for (i, s) in steps.iter().enumerate() {
            tr.time_s.push(i as f64);
            tr.distance_m.push(i as f64);
            tr.speed_mps.push(s.v_kmh / 3.6);
            tr.demand_current_a.push(s.demand_a);
            tr.motor_current_a.push(s.motor_a);
            tr.battery_current_a.push(s.battery_a);
            tr.brake_force_n.push(s.brake_n);
            tr.gear.push(s.gear);
        }
        tr
    }

    const HOLD: S = S {
        v_kmh: 60.0,
        demand_a: 3.0,
        motor_a: 3.0,
        battery_a: 2.0,
        brake_n: 0.0,
        gear: 5,
    };
    const CAPPED: S = S {
        v_kmh: 40.0,
        demand_a: 20.0,
        motor_a: 8.0,
        battery_a: 5.0,
        brake_n: 0.0,
        gear: 3,
    };
    const COAST: S = S {
        v_kmh: 50.0,
        demand_a: 0.0,
        motor_a: 0.0,
        battery_a: 0.0,
        brake_n: 0.0,
        gear: 5,
    };

    fn corners() -> Vec<Corner> {
        vec![Corner {
            turn: 1,
            name: "First".into(),
            start_m: 300.0,
            apex_m: 320.0,
            end_m: 340.0,
            min_radius_m: 50.0,
        }]
    }

    fn kinds(rows: &[ActionRow]) -> Vec<String> {
        rows.iter().map(|r| r.action.words()).collect()
    }

    #[test]
    fn each_label_is_its_own_stretch() {
        let mut s = vec![CAPPED; 200];
        s.extend(vec![HOLD; 200]);
        s.extend(vec![COAST; 200]);
        s.extend((0..100).map(|i| S {
            v_kmh: 50.0 - 0.2 * i as f64,
            brake_n: 100.0,
            ..COAST
        }));
        let rows = actions(&trace(&s), &corners(), 1000.0);
        assert_eq!(
            kinds(&rows),
            [
                "hold 5.0 A",
                "shift 3→5",
                "hold 60 km/h",
                "coast",
                "brake to 30 km/h"
            ]
        );
        assert_eq!(rows[2].start_m, 200.0);
        assert_eq!(rows[2].end_m, 400.0);
        assert_eq!(rows[2].place, "100 m before T1 First");
        assert_eq!(rows[0].place, "300 m before T1 First");
        assert_eq!(rows[3].place, "60 m after T1 First");
    }

    #[test]
    fn a_short_stretch_joins_a_neighbour_that_keeps_its_promise() {
        // A 5 m gap at 0 A (the hub shifting) inside a held speed: one stretch.
        let mut s = vec![HOLD; 100];
        s.extend(vec![
            S {
                v_kmh: 60.0,
                ..COAST
            };
            5
        ]);
        s.extend(vec![HOLD; 100]);
        let rows = actions(&trace(&s), &[], 1000.0);
        assert_eq!(kinds(&rows), ["hold 60 km/h"]);
        // 5 m of current inside a coast cannot join it (the coast would draw current), and it
        // cannot join the hold either: it stays.
        let mut s = vec![COAST; 100];
        s.extend(vec![CAPPED; 5]);
        s.extend(vec![COAST; 100]);
        let rows = actions(&trace(&s), &[], 1000.0);
        assert_eq!(
            kinds(&rows),
            ["coast", "shift 5→3", "hold 5.0 A", "shift 3→5", "coast"]
        );
    }

    #[test]
    fn a_held_speed_that_drifts_is_split_and_stays_in_its_band() {
        let s: Vec<S> = (0..1000)
            .map(|i| S {
                v_kmh: 50.0 + 0.01 * i as f64,
                ..HOLD
            })
            .collect();
        let tr = trace(&s);
        let rows = actions(&tr, &[], 1000.0);
        assert_eq!(rows.len(), 4, "{:?}", kinds(&rows));
        for r in &rows {
            let Action::HoldSpeed { speed_kmh } = r.action else {
                panic!("{:?}", r.action)
            };
            for i in r.steps.0..r.steps.1 {
                assert!((tr.speed_mps[i] * 3.6 - speed_kmh).abs() <= 0.5 * HOLD_SPEED_BAND_KMH);
            }
        }
    }

    #[test]
    fn close_gear_changes_are_one_shift_row_and_every_change_is_kept() {
        let mut s = vec![HOLD; 100];
        for g in (1..5).rev() {
            s.extend(vec![S { gear: g, ..HOLD }; 5]);
        }
        s.extend(vec![S { gear: 1, ..HOLD }; 100]);
        s.extend(vec![S { gear: 2, ..HOLD }; 100]);
        let rows = actions(&trace(&s), &[], 1000.0);
        let shifts: Vec<_> = rows
            .iter()
            .filter(|r| matches!(r.action, Action::Shift { .. }))
            .collect();
        assert_eq!(shifts.len(), 2);
        assert_eq!(shifts[0].action, Action::Shift { from: 5, to: 1 });
        assert_eq!((shifts[0].start_m, shifts[0].end_m), (100.0, 115.0));
        assert_eq!(shifts[1].action, Action::Shift { from: 1, to: 2 });
    }
}
