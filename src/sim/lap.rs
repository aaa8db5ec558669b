//! The scalar reference simulator: one lap, with a full trace.

use super::step::{
    Kernel, Lane, LaneConsts, LaneState, LapStart, LapStatus, LapStrategy, StepReport, Totals,
    step_with,
};
use crate::model::Car;
use crate::model::track::Track;
use crate::model::vehicle::VehicleParams;

/// The outcome of one lap, without its trace. The batch simulator returns one per lane.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LapSummary {
    /// How the lap ended.
    pub status: LapStatus,
    /// Lap time, s (the time the lap ran for, if it did not finish).
    pub lap_time_s: f64,
    /// Distance covered, m.
    pub distance_m: f64,
    /// Battery terminal energy out, W·h.
    pub energy_wh: f64,
    /// Charge out, A·h.
    pub charge_ah: f64,
    /// SOC at the start.
    pub soc_start: f64,
    /// SOC at the end.
    pub soc_end: f64,
    /// Largest battery current, A.
    pub max_battery_current_a: f64,
    /// Largest breaker heat, fraction of trip (≥ 1 means it tripped).
    pub max_breaker_heat: f64,
    /// Lowest battery terminal voltage, V.
    pub min_battery_voltage_v: f64,
    /// Gear shifts.
    pub shifts: u32,
    /// Breaker trips.
    pub breaker_trips: u32,
    /// Speed at the end, m/s.
    pub end_speed_mps: f64,
}

impl LapSummary {
    /// Summary of a lane's final state.
    pub fn of(st: &LaneState, soc_start: f64) -> Self {
        let t = &st.totals;
        LapSummary {
            status: st.status,
            lap_time_s: st.time_s,
            distance_m: st.distance_m,
            energy_wh: t.battery_energy_j / 3600.0,
            charge_ah: t.charge_c / 3600.0,
            soc_start,
            soc_end: st.soc,
            max_battery_current_a: t.max_battery_current_a,
            max_breaker_heat: t.max_breaker_heat,
            min_battery_voltage_v: t.min_battery_voltage_v,
            shifts: t.shifts,
            breaker_trips: t.breaker_trips,
            end_speed_mps: st.speed_mps,
        }
    }

    /// True if the lap crossed the line.
    pub fn finished(&self) -> bool {
        self.status == LapStatus::Finished
    }
}

/// One row per step: the state at the start of the step and what the step computed; a last row
/// holds the state at the end of the lap.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Time, s.
    pub time_s: Vec<f64>,
    /// Distance from the line, m.
    pub distance_m: Vec<f64>,
    /// Speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Target speed, m/s.
    pub target_speed_mps: Vec<f64>,
    /// Acceleration over the step, m/s².
    pub accel_mps2: Vec<f64>,
    /// Elevation, m.
    pub elevation_m: Vec<f64>,
    /// Grade (sin θ).
    pub grade: Vec<f64>,
    /// Gear, 1-based.
    pub gear: Vec<u32>,
    /// Motor speed, rpm.
    pub motor_speed_rpm: Vec<f64>,
    /// Motor torque, N·m.
    pub motor_torque_nm: Vec<f64>,
    /// Driver demand, A.
    pub demand_current_a: Vec<f64>,
    /// Motor current, A.
    pub motor_current_a: Vec<f64>,
    /// Battery current, A.
    pub battery_current_a: Vec<f64>,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: Vec<f64>,
    /// SOC.
    pub soc: Vec<f64>,
    /// Breaker heat, fraction of trip.
    pub breaker_heat: Vec<f64>,
    /// Tractive force, N.
    pub tractive_force_n: Vec<f64>,
    /// Aerodynamic drag, N.
    pub aero_force_n: Vec<f64>,
    /// Rolling resistance, N.
    pub rolling_force_n: Vec<f64>,
    /// Brake force, N.
    pub brake_force_n: Vec<f64>,
}

impl Trace {
    fn push(&mut self, st: &LaneState, r: &StepReport, heat: f64) {
        self.time_s.push(st.time_s);
        self.distance_m.push(st.distance_m);
        self.speed_mps.push(st.speed_mps);
        self.target_speed_mps.push(r.target_mps);
        self.accel_mps2.push(r.accel_mps2);
        self.elevation_m.push(r.road.elevation_m);
        self.grade.push(r.road.sin_grade);
        self.gear.push(st.gear as u32 + 1);
        self.motor_speed_rpm.push(r.motor_speed_rpm);
        self.motor_torque_nm.push(r.motor_torque_nm);
        self.demand_current_a.push(r.demand_a);
        self.motor_current_a.push(r.elec.motor_current_a);
        self.battery_current_a.push(r.elec.battery_current_a);
        self.battery_voltage_v.push(r.elec.battery_voltage_v);
        self.soc.push(st.soc);
        self.breaker_heat.push(heat);
        self.tractive_force_n.push(r.tractive_n);
        self.aero_force_n.push(r.load.aero_n);
        self.rolling_force_n.push(if st.speed_mps > 0.0 {
            r.load.rolling_n
        } else {
            0.0
        });
        self.brake_force_n.push(r.brake_n);
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True if there are no rows.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// Where the energy of a lap went, J: the work of each force and the losses of each component.
/// Kept by the scalar recorder from each step's report (the batch simulator does not need it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyBreakdown {
    /// Work of the tractive force, J.
    pub wheel_work_j: f64,
    /// Work against aerodynamic drag, J.
    pub aero_work_j: f64,
    /// Work against rolling resistance, J.
    pub rolling_work_j: f64,
    /// Work against the grade, J (net; negative when descending).
    pub grade_work_j: f64,
    /// Work of the brakes, J.
    pub brake_work_j: f64,
    /// Motor losses (copper and friction), J.
    pub motor_loss_j: f64,
    /// Controller losses, J.
    pub controller_loss_j: f64,
    /// Chain and hub losses, J.
    pub drivetrain_loss_j: f64,
}

impl EnergyBreakdown {
    /// Adds one step's contributions.
    pub fn add(&mut self, car: &Car, r: &StepReport) {
        let (h, dx) = (r.h_s, r.dx_m);
        let e = &r.elec;
        let p_batt = e.battery_voltage_v * e.battery_current_a;
        let p_motor = e.motor_voltage_v * e.motor_current_a;
        let p_shaft = r.motor_torque_nm * r.motor_speed_rpm * crate::model::motor::RPM_TO_RAD_PER_S;
        self.motor_loss_j += (p_motor - p_shaft) * h;
        self.controller_loss_j += (p_batt - p_motor) * h;
        self.drivetrain_loss_j += p_shaft * (1.0 - car.gears.efficiency[r.gear]) * h;
        self.wheel_work_j += r.tractive_n * dx;
        self.aero_work_j += r.load.aero_n * dx;
        self.rolling_work_j += r.load.rolling_n * dx;
        self.grade_work_j += r.load.grade_n * dx;
        self.brake_work_j += r.brake_n * dx;
    }
}

/// A lap with its trace and totals.
#[derive(Debug, Clone, PartialEq)]
pub struct LapRun {
    /// Summary.
    pub summary: LapSummary,
    /// Summary totals.
    pub totals: Totals,
    /// Where the energy went.
    pub breakdown: EnergyBreakdown,
    /// Per-step trace.
    pub trace: Trace,
    /// Final state (carries SOC and breaker heat into the next attack).
    pub end: LaneState,
}

/// Runs one lap from `start` without a trace (the scalar path of the benchmarks); returns the
/// summary and the end state.
pub fn lap_summary<L: LapStrategy>(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    params: &VehicleParams,
    strategy: &L,
    start: &LapStart,
) -> (LapSummary, LaneState) {
    let lane = Lane::new(car, params);
    let mut st = LaneState::start(car, strategy, start);
    super::batch::run_to_end(car, track, kernel, &lane, strategy, &mut st);
    (LapSummary::of(&st, start.soc), st)
}

/// Runs one lap from `start` and records every step.
pub fn run_lap<L: LapStrategy>(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    params: &VehicleParams,
    strategy: &L,
    start: &LapStart,
) -> LapRun {
    let consts = LaneConsts::splat(car, kernel, &Lane::new(car, params));
    let mut st = LaneState::start(car, strategy, start);
    let mut trace = Trace::default();
    let mut breakdown = EnergyBreakdown::default();
    let expected_steps = (track.length_m / 10.0 / kernel.dt_s) as usize;
    trace.time_s.reserve(expected_steps);
    while st.status == LapStatus::Running {
        let before = st;
        let heat = car.breaker.heat_fraction(&st.breaker);
        let r = step_with(car, track, kernel, &consts, strategy, &mut st);
        if st.status == LapStatus::NumericalFailure {
            // The step changed nothing and its report may not be finite: not a row.
            break;
        }
        breakdown.add(car, &r);
        // The row shows the gear chosen for the step; the rest of the state as it was before it.
        let mut row = before;
        row.gear = st.gear;
        trace.push(&row, &r, heat);
    }
    // Closing row: the end state, with the last step's electrical point.
    if let Some(&last_i) = trace.battery_current_a.last() {
        let last_v = *trace.battery_voltage_v.last().unwrap_or(&0.0);
        let mut r = StepReport::default();
        let road = track.at(st.distance_m);
        r.road = road;
        r.target_mps = strategy
            .target_speed_mps(st.distance_m)
            .min(road.speed_limit_mps);
        r.elec.battery_current_a = last_i;
        r.elec.battery_voltage_v = last_v;
        r.motor_speed_rpm = st.speed_mps * car.gears.rpm_per_mps[st.gear];
        trace.push(&st, &r, car.breaker.heat_fraction(&st.breaker));
    }
    LapRun {
        summary: LapSummary::of(&st, start.soc),
        totals: st.totals,
        breakdown,
        trace,
        end: st,
    }
}
