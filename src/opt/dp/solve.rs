//! The transition, the backward pass and the forward pass of the dynamic programme.
//!
//! **Transition.** From speed `v₀` at the start of a stage of length `h`, with a demand `d` in
//! gear `g` and the pack at the stage's SOC, the controller delivers
//! [`Controller::deliver`](crate::model::controller::Controller::deliver) under the cap the
//! low-voltage cutback leaves ([`Controller::cap_for_voltage_a`](crate::model::controller::Controller::cap_for_voltage_a));
//! the motor map gives the torque, the hub passes it if positive, the gear's factor makes it a
//! wheel force, and [`vehicle::acceleration_mps2`] the acceleration `a` with the road load at
//! `v₀` — the step kernel's sequence, with the forces held over the stage as the kernel holds
//! them over a step. Then `v₁² = v₀² + 2 a h` and the stage takes `2 h / (v₀ + v₁)`. A stage whose
//! terminal voltage falls below the cut-off, or on which the car stops, is infeasible. Above the
//! cornering envelope ē the simulator's driver demands nothing and its automatic brake acts
//! (`m · min((v − ē) / τ, a_max)`); so there the only control is that, integrated over the stage
//! in the simulator's own steps. The driver never brakes otherwise.
//!
//! **Backward pass.** `J_N = 0`; `J_k(v) = min over controls of [Δt + J_{k+1}(v₁)]` with `J_{k+1}`
//! interpolated linearly on the speed grid, which reaches 3 m/s above the highest envelope.
//! Parallel across the speed grid.
//!
//! **Forward pass.** From the start speed, each stage takes the control that minimises the same
//! expression at the actual speed and SOC (so the trajectory never interpolates a policy), and
//! integrates the charge. Its SOC by stage feeds the next backward pass.

use rayon::prelude::*;

use super::drive::{Drive, DriveRow, DriveStamp, GridSteps};
use super::grid::{SpeedGrid, stage_nodes_m};
use super::{DpError, DpSettings};
use crate::model::Car;
use crate::model::battery::PackState;
use crate::model::breaker::BreakerState;
use crate::model::motor::RPM_TO_RAD_PER_S;
use crate::model::num::max;
use crate::model::track::{Track, TrackPoint};
use crate::model::vehicle::{self, RoadLoad};
use crate::sim::step::Lane;

/// One stage of the solution, as driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpStage {
    /// Distance at the stage's start, m.
    pub distance_m: f64,
    /// Stage length, m.
    pub length_m: f64,
    /// Speed at the start, m/s.
    pub speed_mps: f64,
    /// Time at the start, s.
    pub time_s: f64,
    /// SOC at the start.
    pub soc: f64,
    /// Gear, 0-based (`None` while coasting).
    pub gear: Option<usize>,
    /// Motor-current demand, A (0 coasting).
    pub demand_a: f64,
    /// Battery current drawn over the stage, A.
    pub battery_current_a: f64,
    /// Terminal voltage over the stage, V.
    pub battery_voltage_v: f64,
    /// True when the envelope capped the speed at the stage's end (the car brakes).
    pub braked: bool,
    /// Battery-current cap in force, A: the DP's cap, or less where the controller's I²t
    /// limiter holds the breaker at its heat limit (at the breaker's state at the stage's start).
    pub cap_a: f64,
}

/// The solution of one attack.
#[derive(Debug, Clone, PartialEq)]
pub struct DpSolution {
    /// Lap time of the forward pass, s.
    pub time_s: f64,
    /// Charge drawn, C.
    pub charge_c: f64,
    /// Battery terminal energy, J.
    pub energy_j: f64,
    /// `∫ I² dt` of the battery current, A² s (what heats the breaker).
    pub current_sq_a2s: f64,
    /// SOC at the finish.
    pub final_soc: f64,
    /// The breaker's state at the finish.
    pub final_breaker: BreakerState,
    /// The largest breaker heat, a fraction of the trip threshold.
    pub max_breaker_heat: f64,
    /// The stages as driven.
    pub stages: Vec<DpStage>,
    /// Lap time after each SOC iteration, s (the first at the start SOC throughout).
    pub iteration_times_s: Vec<f64>,
    /// Speed-grid points.
    pub grid_points: usize,
    /// Controls per state.
    pub controls: usize,
}

/// What one transition gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Step {
    /// Speed at the end, m/s.
    pub(crate) v1: f64,
    /// Time taken, s.
    pub(crate) dt: f64,
    /// Battery current, A.
    pub(crate) i_b: f64,
    /// Terminal voltage, V.
    pub(crate) v_b: f64,
}

/// The running sums of a forward pass.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Tally {
    /// Time, s.
    pub(super) time_s: f64,
    /// Charge drawn, C.
    pub(super) charge_c: f64,
    /// Battery terminal energy, J.
    pub(super) energy_j: f64,
    /// `∫ I² dt`, A² s.
    pub(super) current_sq_a2s: f64,
}

impl Tally {
    /// Adds `dt` seconds at battery current `i_b` and terminal voltage `v_b`; the charge, C.
    pub(super) fn add(&mut self, dt: f64, i_b: f64, v_b: f64) -> f64 {
        self.time_s += dt;
        self.charge_c += i_b * dt;
        self.energy_j += i_b * v_b * dt;
        self.current_sq_a2s += i_b * i_b * dt;
        i_b * dt
    }
}

/// A control: coasting, or demand `demand_a` in gear `gear`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Control {
    /// Gear, 0-based (`None`: coasting).
    pub(crate) gear: Option<usize>,
    /// Motor-current demand, A.
    pub(crate) demand_a: f64,
}

pub(crate) struct Problem<'a> {
    pub(super) car: &'a Car,
    pub(super) track: &'a Track,
    pub(super) lane: Lane,
    pub(super) nodes: Vec<f64>,
    pub(super) roads: Vec<TrackPoint>,
    pub(super) grid: SpeedGrid,
    /// Coasting first, then `levels` demands per gear, gear by gear.
    pub(super) controls: Vec<Control>,
    pub(super) cap_a: f64,
    /// The battery-current cap of each stage in the backward pass, A: `cap_a`, or the I²t
    /// limiter's cap at the breaker's state along the previous solution.
    pub(super) stage_cap_a: Vec<f64>,
    /// The simulator's step, s (the automatic brake is integrated with it).
    pub(super) dt_s: f64,
    /// λ_q, s/C.
    charge_price: f64,
    /// λ_h / I_rated², s/(A² s).
    heat_price: f64,
}

impl<'a> Problem<'a> {
    /// The problem of `s` on `track`, its settings checked.
    pub(crate) fn new(car: &'a Car, track: &'a Track, s: &DpSettings) -> Result<Self, DpError> {
        if !(s.stage_m > 0.0 && s.stage_m <= 50.0) {
            return Err(DpError::Settings(format!(
                "stage length must be in (0, 50] m, got {}",
                s.stage_m
            )));
        }
        if !(s.speed_step_mps > 0.0 && s.speed_step_mps <= 2.0) {
            return Err(DpError::Settings(format!(
                "speed step must be in (0, 2] m/s, got {}",
                s.speed_step_mps
            )));
        }
        if s.levels == 0
            || s.cap_a.is_nan()
            || s.cap_a < 0.0
            || !(s.soc_start > 0.0 && s.soc_start <= 1.0)
        {
            return Err(DpError::Settings(
                "needs levels ≥ 1, a cap ≥ 0 A and a start SOC in (0, 1]".into(),
            ));
        }
        let nodes = stage_nodes_m(track.length_m, s.stage_m);
        let roads: Vec<TrackPoint> = nodes.iter().map(|&x| track.at(x)).collect();
        // The grid reaches 3 m/s above the highest envelope (the car may overshoot it while the
        // automatic brake acts), or the settings' top speed where there is none.
        let top = roads
            .iter()
            .map(|r| (r.speed_limit_mps + 3.0).min(s.max_speed_mps))
            .fold(s.start_speed_mps, f64::max);
        let grid = SpeedGrid::new(s.speed_step_mps, top);
        let rating = car.controller.motor_current_rating_a;
        let mut controls = vec![Control {
            gear: None,
            demand_a: 0.0,
        }];
        for g in 0..car.gears.rpm_per_mps.len() {
            for l in 1..=s.levels {
                controls.push(Control {
                    gear: Some(g),
                    demand_a: rating * l as f64 / s.levels as f64,
                });
            }
        }
        Ok(Problem {
            car,
            track,
            lane: Lane::new(car, &car.params),
            stage_cap_a: vec![s.cap_a; nodes.len() - 1],
            nodes,
            roads,
            grid,
            controls,
            cap_a: s.cap_a,
            dt_s: s.dt_s,
            charge_price: s.prices.charge_s_per_c,
            heat_price: s.prices.heat_s_per_k2s / (car.breaker.rated_current_a.powi(2)),
        })
    }

    /// The stage cost of a step: its time plus the prices of its charge and heat,
    /// `Δt + λ_q I Δt + λ_h (I / I_rated)² Δt` (exactly `Δt` at zero prices).
    #[inline]
    pub(super) fn cost(&self, s: &Step) -> f64 {
        s.dt + s.dt * s.i_b * (self.charge_price + self.heat_price * s.i_b)
    }

    /// The record of stage `k` (or of the stages to `end` for a shift) driven from `v` at `soc`
    /// after `sum`, with gear `gear`, demand `demand_a` and battery current and voltage `i_b`,
    /// `v_b`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn record(
        &self,
        (k, end): (usize, usize),
        v: f64,
        soc: f64,
        sum: &Tally,
        gear: Option<usize>,
        demand_a: f64,
        (i_b, v_b, cap_a): (f64, f64, f64),
    ) -> DpStage {
        DpStage {
            distance_m: self.nodes[k],
            length_m: self.nodes[end] - self.nodes[k],
            speed_mps: v,
            time_s: sum.time_s,
            soc,
            gear,
            demand_a,
            battery_current_a: i_b,
            battery_voltage_v: v_b,
            braked: v > self.roads[k].speed_limit_mps,
            cap_a,
        }
    }

    /// The transition from `v0` over stage `k` with pack state `pack` under the cap `cap_a`.
    #[inline]
    pub(crate) fn step_at(
        &self,
        k: usize,
        pack: &PackState,
        v0: f64,
        c: Control,
        cap_a: f64,
    ) -> Option<Step> {
        let h = self.nodes[k + 1] - self.nodes[k];
        if v0 > self.roads[k].speed_limit_mps {
            // Above the envelope the PID demands nothing and the automatic brake acts.
            return if c.gear.is_none() {
                self.brake(k, v0, pack)
            } else {
                None
            };
        }
        self.step_on(&self.roads[k], h, pack, v0, c, cap_a)
    }

    /// The battery-current cap on stage `k` from `v0` with the breaker in state `br`: the DP's
    /// cap, or the controller's I²t limiter's (`Controller::breaker_heat_limit`), the current
    /// that held over the stage's time at `v0` leaves the breaker at the limit.
    pub(super) fn limiter_cap_a(&self, k: usize, br: &BreakerState, v0: f64) -> f64 {
        let car = self.car;
        match car.controller.breaker_heat_limit {
            None => self.cap_a,
            Some(limit) => {
                let h = self.nodes[k + 1] - self.nodes[k];
                let d = car.breaker.decay(h / v0.max(1.0));
                car.breaker
                    .cap_for_heat_a(br, limit, &d, self.cap_a * self.lane_inv_strings())
                    / self.lane_inv_strings()
            }
        }
    }

    /// 1 / the pack's parallel strings (the breaker carries one string's current).
    #[inline]
    pub(super) fn lane_inv_strings(&self) -> f64 {
        1.0 / self.car.battery.strings_in_parallel as f64
    }

    /// Heats the breaker `br` with battery current `i_b` for `dt` s; the heat (fraction).
    pub(super) fn heat(&self, br: &mut BreakerState, i_b: f64, dt: f64) -> f64 {
        let b = &self.car.breaker;
        b.heat(br, i_b * self.lane_inv_strings(), &b.decay(dt))
    }

    /// The transition from `v0` at or below the envelope over `h` metres of road `road`, the
    /// forces held (the kernel's sequence: [`Self::drive`], the road load, [`Self::motion`]).
    #[inline]
    pub(super) fn step_on(
        &self,
        road: &TrackPoint,
        h: f64,
        pack: &PackState,
        v0: f64,
        c: Control,
        cap_a: f64,
    ) -> Option<Step> {
        let d = self.drive(pack, v0, c, cap_a)?;
        self.motion(h, v0, d, &self.load(road, v0))
    }

    /// The road load at `v0` on road `road`.
    #[inline]
    pub(super) fn load(&self, road: &TrackPoint, v0: f64) -> RoadLoad {
        self.lane.road.at(v0, road.sin_grade, road.cos_grade)
    }

    /// The controller's and the motor's side of control `c` at `v0` with pack state `pack` under
    /// the cap `cap_a` (the cap after the low-voltage cutback, the delivered current, the motor
    /// map, the freewheel and the gear's factor): `None` below the cut-off voltage. It does not
    /// depend on the road.
    #[inline]
    pub(super) fn drive(&self, pack: &PackState, v0: f64, c: Control, cap_a: f64) -> Option<Drive> {
        let car = self.car;
        let (tractive_n, i_b, v_b, limited) = match c.gear {
            None => (0.0, 0.0, pack.ocv_v, false),
            Some(g) => {
                let rpm = v0 * car.gears.rpm_per_mps[g];
                let cap = car.controller.cap_for_voltage_a(pack, cap_a);
                let elec = car.controller.deliver(
                    &car.motor,
                    pack,
                    c.demand_a,
                    rpm * RPM_TO_RAD_PER_S,
                    cap,
                );
                let torque = if elec.motor_current_a > 0.0 {
                    max(car.motor.torque_nm(elec.motor_current_a, rpm), 0.0)
                } else {
                    0.0
                };
                (
                    torque * car.gears.force_per_nm[g],
                    elec.battery_current_a,
                    elec.battery_voltage_v,
                    elec.limited,
                )
            }
        };
        // (Not `>=`: a NaN voltage passes, as the DP's transition always let it.)
        if v_b < car.battery.cutoff_voltage_v {
            return None;
        }
        Some(Drive {
            tractive_n,
            i_b,
            v_b,
            limited,
        })
    }

    /// The motion over `h` metres from `v0` under the drive `d` and the road load `load`, the
    /// forces held: `None` if the car stops.
    #[inline]
    pub(super) fn motion(&self, h: f64, v0: f64, d: Drive, load: &RoadLoad) -> Option<Step> {
        let a = vehicle::acceleration_mps2(self.lane.inv_m_eff_kg, v0, d.tractive_n, 0.0, load);
        let v1_sq = v0 * v0 + 2.0 * a * h;
        if v1_sq <= 0.0 {
            return None;
        }
        let v1 = v1_sq.sqrt();
        Some(Step {
            v1,
            dt: 2.0 * h / (v0 + v1),
            i_b: d.i_b,
            v_b: d.v_b,
        })
    }

    /// Coasting with the automatic brake over stage `k` from `v0`, integrated in the simulator's
    /// steps as the step kernel does: the brake force `m · min((v − ē) / τ, a_max)` while the
    /// speed is above the envelope ē, the forces held over each step.
    pub(crate) fn brake(&self, k: usize, v0: f64, pack: &PackState) -> Option<Step> {
        self.brake_over(self.nodes[k], self.nodes[k + 1], v0, pack)
    }

    /// Coasting from `start` to `end` at `v0` with the automatic brake as a [`Step`] (no current
    /// drawn, the terminal voltage the pack's open-circuit one); `None` if the car stops.
    pub(super) fn brake_over(
        &self,
        start: f64,
        end: f64,
        v0: f64,
        pack: &PackState,
    ) -> Option<Step> {
        let (v, t) = self.coast(start, end, v0, f64::INFINITY)?;
        Some(Step {
            v1: v,
            dt: t,
            i_b: 0.0,
            v_b: pack.ocv_v,
        })
    }

    /// Coasting without drive from `start` at `v0`, the automatic brake acting above the
    /// envelope, in the simulator's steps, until `end` or until `time_s` has passed (the last
    /// step shortened to meet either): the speed and the time at the stop, or `None` if the car
    /// stops. Its distance is `end` unless the time ran out first (then see [`Self::coast_for`]).
    pub(super) fn coast(&self, start: f64, end: f64, v0: f64, time_s: f64) -> Option<(f64, f64)> {
        self.coast_for(start, end, v0, time_s)
            .map(|(_, v, t)| (v, t))
    }

    /// As [`Self::coast`], also returning the distance reached.
    pub(super) fn coast_for(
        &self,
        start: f64,
        end: f64,
        v0: f64,
        time_s: f64,
    ) -> Option<(f64, f64, f64)> {
        let car = self.car;
        let (mut x, mut v, mut t) = (start, v0, 0.0);
        let inv_tau = 1.0 / car.brakes.response_time_s;
        while x < end {
            let road = self.track.at(x);
            let env = road.speed_limit_mps;
            let brake = if v > env {
                self.lane.params.mass_kg * ((v - env) * inv_tau).min(car.brakes.max_decel_mps2)
            } else {
                0.0
            };
            let load = self.lane.road.at(v, road.sin_grade, road.cos_grade);
            let a = vehicle::acceleration_mps2(self.lane.inv_m_eff_kg, v, 0.0, brake, &load);
            let h = self.dt_s.min(time_s - t);
            let (dx, v1, _) = vehicle::integrate(v, a, h);
            if v1 <= 0.0 {
                return None;
            }
            if x + dx >= end {
                let h = vehicle::time_to_cover_s(v, a, end - x);
                t += h;
                v += a * h;
                x = end;
            } else {
                t += h;
                x += dx;
                v = v1;
                if t >= time_s {
                    break;
                }
            }
        }
        (v > 0.0).then_some((x, v, t))
    }

    /// The best control against the cost-to-go `next` (at the stage's end node), `step` giving
    /// each control's step (by its index in `controls`) and whether the controller limited it:
    /// its cost, the control and the step.
    #[inline]
    fn best(
        &self,
        next: &[f64],
        mut step: impl FnMut(usize) -> Option<(Step, bool)>,
    ) -> Option<(f64, Control, Step)> {
        let mut best: Option<(f64, Control, Step)> = None;
        // A level whose step equals the level below's in the same gear is limited by the
        // controller, and so is every level above it (`Controller::deliver`): skip the gear's rest.
        // So is every level above one the controller reports limited (they give its step).
        let mut before: Option<(Option<usize>, Step)> = None;
        let mut saturated: Option<usize> = None;
        for (i, &c) in self.controls.iter().enumerate() {
            if c.gear.is_some() && c.gear == saturated {
                continue;
            }
            if let Some((s, limited)) = step(i) {
                if c.gear.is_some() && before == Some((c.gear, s)) {
                    saturated = c.gear;
                    continue;
                }
                if limited {
                    saturated = c.gear;
                }
                before = Some((c.gear, s));
                let cost = self.cost(&s) + self.grid.interpolate(next, s.v1);
                if cost < best.map_or(f64::INFINITY, |b| b.0) {
                    best = Some((cost, c, s));
                }
            }
        }
        best
    }

    /// Backward pass with the pack at `soc[k]` on stage k; returns `J` by node, row-major.
    fn backward(&self, soc: &[f64]) -> Vec<f64> {
        let n = self.nodes.len() - 1;
        let len = self.grid.len;
        let mut j_all = vec![0.0; (n + 1) * len];
        let mut drives = vec![DriveRow::new(self.controls.len()); len];
        let mut stamps = DriveStamp::default();
        for k in (0..n).rev() {
            let (head, tail) = j_all.split_at_mut((k + 1) * len);
            let next = &tail[..len];
            let row = &mut head[k * len..];
            let pack = self.car.battery.pack_at(soc[k]);
            let stamp = stamps.of(soc[k], self.stage_cap_a[k]);
            row[..len]
                .par_iter_mut()
                .zip(drives.par_iter_mut())
                .enumerate()
                .for_each(|(j, (out, drive))| {
                    let v = self.grid.speed_mps(j);
                    let mut steps = GridSteps::new(self, k, &pack, v, stamp, drive);
                    *out = self
                        .best(next, |c| steps.step_limited(self, c))
                        .map_or(f64::INFINITY, |b| b.0);
                });
        }
        j_all
    }

    /// Forward pass from the start against the cost-to-go `j_all`.
    fn forward(&self, s: &DpSettings, j_all: &[f64]) -> Result<DpSolution, DpError> {
        let n = self.nodes.len() - 1;
        let len = self.grid.len;
        let per_c = self.lane.soc_per_coulomb;
        let (mut v, mut soc) = (s.start_speed_mps, s.soc_start);
        let mut sum = Tally::default();
        let (mut br, mut hottest) = (s.breaker_start, 0.0f64);
        let mut stages = Vec::with_capacity(n);
        for k in 0..n {
            if soc <= 0.0 {
                return Err(DpError::Infeasible);
            }
            let pack = self.car.battery.pack_at(soc);
            let next = &j_all[(k + 1) * len..(k + 2) * len];
            let cap = self.limiter_cap_a(k, &br, v);
            let (cost, c, st) = self
                .best(next, |i| {
                    // (No shortcut on the actual speed: each level is stepped.)
                    self.step_at(k, &pack, v, self.controls[i], cap)
                        .map(|s| (s, false))
                })
                .ok_or(DpError::Infeasible)?;
            if !cost.is_finite() {
                return Err(DpError::Infeasible);
            }
            stages.push(self.record(
                (k, k + 1),
                v,
                soc,
                &sum,
                c.gear,
                c.demand_a,
                (st.i_b, st.v_b, cap),
            ));
            soc -= sum.add(st.dt, st.i_b, st.v_b) * per_c;
            hottest = hottest.max(self.heat(&mut br, st.i_b, st.dt));
            v = st.v1;
        }
        Ok(DpSolution {
            time_s: sum.time_s,
            charge_c: sum.charge_c,
            energy_j: sum.energy_j,
            current_sq_a2s: sum.current_sq_a2s,
            final_soc: soc,
            final_breaker: br,
            max_breaker_heat: hottest,
            stages,
            iteration_times_s: Vec::new(),
            grid_points: len,
            controls: self.controls.len(),
        })
    }
}

/// Solves one attack of `car` on `track`: the backward pass at the start SOC, then passes with
/// the SOC of the previous solution until the lap time moves by less than 1 ms (or
/// `max_iterations`).
pub fn solve_lap(car: &Car, track: &Track, s: &DpSettings) -> Result<DpSolution, DpError> {
    let mut p = Problem::new(car, track, s)?;
    let n = p.nodes.len() - 1;
    let mut soc = vec![s.soc_start; n];
    let mut times = Vec::new();
    let mut last: Option<DpSolution> = None;
    for _ in 0..s.max_iterations.max(1) {
        let j_all = p.backward(&soc);
        let sol = p.forward(s, &j_all)?;
        times.push(sol.time_s);
        let settled = last
            .as_ref()
            .is_some_and(|l| (l.time_s - sol.time_s).abs() < 1e-3);
        soc = sol.stages.iter().map(|st| st.soc).collect();
        p.stage_cap_a = sol.stages.iter().map(|st| st.cap_a).collect();
        last = Some(sol);
        if settled {
            break;
        }
    }
    // The loop above runs at least once (its count is ≥ 1), and each pass sets `last`.
    let mut sol = last.expect("at least one iteration");
    sol.iteration_times_s = times;
    Ok(sol)
}
