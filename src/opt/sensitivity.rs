//! Sensitivity of the race time to the car's physical parameters: what a team should improve
//! first.
//!
//! Each parameter p is moved by ±h·p (a relative step h) and the race is run at both points; the
//! central difference `(T(p + h p) − T(p − h p)) / (2 h p)` gives the seconds of race time per unit
//! of p, and `· p / 100` per 1 % of p. Its error is O(h²) for a smooth response, against O(h) for a
//! one-sided difference, and the two races share every other input, so that the discretisation of
//! the simulator (0.05 s steps, the driver's PID, gear shifts) enters both alike. The step is a
//! trade between that discretisation, which a too small step amplifies (a 1 ms change of a lap
//! divided by a tiny Δp), and the curvature of the response, which a too large one folds in
//! (`docs/fidelity.md` gives the measured comparison of steps).
//!
//! With the plan held fixed, both races drive the same strategy: the difference is what the car
//! alone buys. With the plan re-optimised (by a caller-given search at both points), it includes
//! what a new plan makes of the change, e.g. the charge a lighter car saves spent on speed.

use super::objective::{Progress, RaceProblem};
use super::search::{SearchSettings, search};
use super::strategy::{RaceStrategy, StrategySpace};
use crate::model::Car;
use crate::model::table::Table1;
use crate::model::track::Track;
use crate::sim::race::{RaceOutcome, RaceRules, run_race};
use crate::sim::{Kernel, LapStrategy, SimSettings};

/// A physical parameter of the car.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parameter {
    /// Mass with driver, kg.
    Mass,
    /// Drag area C_d·A, m².
    DragArea,
    /// Rolling-resistance coefficient C_rr.
    RollingResistance,
    /// Drivetrain efficiency (the chain's; every gear's overall efficiency scales with it).
    DrivetrainEfficiency,
    /// Cell capacity, Ah.
    CellCapacity,
    /// Cell resistance (the whole R(SOC) table scaled; reported per mΩ at SOC 0.5).
    CellResistance,
    /// Breaker's ultimate-trip multiple.
    BreakerMultiple,
    /// Battery cut-off voltage, V (the controller's undervoltage cutback moves with it).
    CutoffVoltage,
}

impl Parameter {
    /// Every parameter, in report order.
    pub const ALL: [Parameter; 8] = [
        Parameter::Mass,
        Parameter::DragArea,
        Parameter::RollingResistance,
        Parameter::DrivetrainEfficiency,
        Parameter::CellCapacity,
        Parameter::CellResistance,
        Parameter::BreakerMultiple,
        Parameter::CutoffVoltage,
    ];

    /// Name in the CSV.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mass => "mass_kg",
            Self::DragArea => "drag_area_m2",
            Self::RollingResistance => "rolling_resistance",
            Self::DrivetrainEfficiency => "chain_efficiency",
            Self::CellCapacity => "cell_capacity_ah",
            Self::CellResistance => "cell_resistance_mohm",
            Self::BreakerMultiple => "breaker_trip_multiple",
            Self::CutoffVoltage => "cutoff_voltage_v",
        }
    }

    /// The reporting unit: its size in the parameter's own unit, and how a change of one unit
    /// reads ("1 kg" more).
    pub fn unit(self) -> (f64, &'static str) {
        match self {
            Self::Mass => (1.0, "1 kg"),
            Self::DragArea => (0.001, "0.001 m² C_d·A"),
            Self::RollingResistance => (0.0001, "0.0001 C_rr"),
            Self::DrivetrainEfficiency => (0.01, "1 point of drivetrain efficiency"),
            Self::CellCapacity => (0.1, "0.1 Ah"),
            Self::CellResistance => (1.0, "1 mΩ per cell"),
            Self::BreakerMultiple => (0.01, "0.01× breaker trip multiple"),
            Self::CutoffVoltage => (1.0, "1 V cut-off"),
        }
    }

    /// The words for less and more of the parameter ("lighter", "heavier").
    pub fn words(self) -> (&'static str, &'static str) {
        match self {
            Self::Mass => ("lighter", "heavier"),
            Self::CutoffVoltage => ("lower", "higher"),
            Self::CellCapacity
            | Self::DrivetrainEfficiency
            | Self::BreakerMultiple
            | Self::DragArea
            | Self::RollingResistance
            | Self::CellResistance => ("less", "more"),
        }
    }

    /// The parameter's value on `car`, in its own unit (the cell resistance in mΩ at SOC 0.5).
    pub fn value(self, car: &Car) -> f64 {
        match self {
            Self::Mass => car.params.mass_kg,
            Self::DragArea => car.params.drag_area_m2,
            Self::RollingResistance => car.params.rolling_resistance,
            Self::DrivetrainEfficiency => car.drivetrain.chain_efficiency,
            Self::CellCapacity => car.params.cell_capacity_ah,
            Self::CellResistance => 1000.0 * car.battery.cell_resistance_ohm.eval(0.5),
            Self::BreakerMultiple => car.breaker.ultimate_trip_multiple,
            Self::CutoffVoltage => car.battery.cutoff_voltage_v,
        }
    }

    /// A copy of `car` with this parameter scaled by `1 + relative`.
    pub fn scaled(self, car: &Car, relative: f64) -> Car {
        let f = 1.0 + relative;
        let mut c = car.clone();
        match self {
            Self::Mass => c.params.mass_kg *= f,
            Self::DragArea => c.params.drag_area_m2 *= f,
            Self::RollingResistance => c.params.rolling_resistance *= f,
            Self::DrivetrainEfficiency => {
                c.drivetrain.chain_efficiency = (c.drivetrain.chain_efficiency * f).min(1.0);
                c.gears = c.drivetrain.gear_table(c.body.wheel_radius_m);
            }
            Self::CellCapacity => c.params.cell_capacity_ah *= f,
            Self::CellResistance => {
                let t = &car.battery.cell_resistance_ohm;
                c.battery.cell_resistance_ohm = Table1::new(
                    "soc",
                    t.axis().points().to_vec(),
                    t.values().iter().map(|r| r * f).collect(),
                )
                // The same axis, and finite values: a validated resistance times a factor
                // near 1 (the study's steps are a unit or 1 %).
                .expect("a scaled table keeps its axis");
            }
            Self::BreakerMultiple => c.breaker.ultimate_trip_multiple *= f,
            Self::CutoffVoltage => {
                let dv = relative * c.battery.cutoff_voltage_v;
                c.battery.cutoff_voltage_v += dv;
                if let Some(u) = &mut c.controller.undervoltage_limit_v {
                    *u += dv;
                }
            }
        }
        c
    }
}

/// One race at a perturbed point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Race time, s.
    pub time_s: f64,
    /// Whether the race counts under the rules.
    pub counts: bool,
}

impl Point {
    /// The point of a race outcome.
    pub fn of(o: &RaceOutcome) -> Self {
        Self {
            time_s: o.total_time_s,
            counts: o.feasible(),
        }
    }
}

/// A central difference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivative {
    /// The race at `p − h p`.
    pub minus: Point,
    /// The race at `p + h p`.
    pub plus: Point,
    /// Seconds of race time per reporting unit of the parameter ([`Parameter::unit`]).
    pub per_unit_s: f64,
    /// Seconds of race time per 1 % of the parameter.
    pub per_percent_s: f64,
}

impl Derivative {
    /// The central difference of `minus` and `plus`, taken at `nominal ± relative · nominal`.
    pub fn central(p: Parameter, nominal: f64, relative: f64, minus: Point, plus: Point) -> Self {
        let dt_dp = (plus.time_s - minus.time_s) / (2.0 * relative * nominal);
        Self {
            minus,
            plus,
            per_unit_s: dt_dp * p.unit().0,
            per_percent_s: dt_dp * nominal / 100.0,
        }
    }

    /// True if both races count.
    pub fn counts(&self) -> bool {
        self.minus.counts && self.plus.counts
    }
}

/// The race of `car` with `strategies` held fixed.
pub fn race_fixed<L: LapStrategy>(
    car: &Car,
    track: &Track,
    sim: SimSettings,
    strategies: &[L],
    rules: &RaceRules,
) -> Point {
    let kernel = Kernel::new(car, track, sim);
    let (_, o) = run_race(car, track, &kernel, &car.params, strategies, rules);
    Point::of(&o)
}

/// The plan-fixed sensitivity of every parameter in `params` at the relative step `relative`.
pub fn plan_fixed<L: LapStrategy + Sync>(
    car: &Car,
    track: &Track,
    sim: SimSettings,
    strategies: &[L],
    rules: &RaceRules,
    params: &[Parameter],
    relative: f64,
) -> Vec<Derivative> {
    use rayon::prelude::*;
    params
        .par_iter()
        .map(|&p| {
            let at = |r: f64| race_fixed(&p.scaled(car, r), track, sim, strategies, rules);
            Derivative::central(p, p.value(car), relative, at(-relative), at(relative))
        })
        .collect()
}

/// The race of `car` with the plan re-optimised from `plan` (the search's first seed, so that the
/// re-optimised race is never worse than the plan held fixed when that counts). Every search uses
/// the same `settings` (seed and budget), so both points of a difference see the same random
/// choices.
#[allow(clippy::too_many_arguments)]
pub fn race_reoptimised(
    car: &Car,
    track: &Track,
    sim: SimSettings,
    rules: &RaceRules,
    space: &StrategySpace,
    plan: &RaceStrategy,
    settings: &SearchSettings,
    progress: &dyn Progress,
) -> Result<Point, argmin::core::Error> {
    let kernel = Kernel::new(car, track, sim);
    let problem = RaceProblem::new(car, track, kernel, *rules, space.clone(), progress);
    problem.set_phase("re-optimise");
    let result = search(&problem, &[space.encode(plan)], settings)?;
    let best = result
        .log
        .best
        .ok_or_else(|| argmin::core::Error::msg("the search evaluated nothing"))?;
    let strategy = space.decode(&best.x);
    let (_, o) = run_race(
        car,
        track,
        &problem.kernel,
        &car.params,
        &strategy.attack_strategies(),
        rules,
    );
    Ok(Point::of(&o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn central_difference_of_a_line_is_its_slope() {
        // T = 1000 + 2 s/kg · (m − 80): at 80 kg ± 2 %.
        let (m, h) = (80.0, 0.02);
        let t = |x: f64| Point {
            time_s: 1000.0 + 2.0 * (x - 80.0),
            counts: true,
        };
        let d = Derivative::central(Parameter::Mass, m, h, t(m * (1.0 - h)), t(m * (1.0 + h)));
        assert!((d.per_unit_s - 2.0).abs() < 1e-12);
        assert!((d.per_percent_s - 1.6).abs() < 1e-12);
    }
}
