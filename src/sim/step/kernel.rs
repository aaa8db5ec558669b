//! The step's physics, written once over a [`Real`]: `f64` for the scalar reference (one car),
//! [`crate::model::real::Lanes`] for the SIMD batch (W cars, one per lane).
//!
//! Every branch on a car's values is a mask and a select: each lane computes both sides and
//! keeps its own, so a lane computes the very bits the scalar step computes (the scalar step is
//! this function at `R = f64`). What stays lane by lane are the table lookups (track, strategy
//! profiles, cell table, motor map: a hinted search and one record per lane, the kernel's
//! gathers), the shift policy (a strategy's own code) and the lap statuses.

use super::{Hints, Kernel, Lane, LaneState, LapStatus, LapStrategy, Totals};
use crate::model::Car;
use crate::model::breaker::{Breaker, BreakerDecay, BreakerState, TripAction, heat_of};
use crate::model::controller::Delivery;
use crate::model::driver::PidState;
use crate::model::motor::RPM_TO_RAD_PER_S;
use crate::model::real::{Mask, Real};
use crate::model::shift::{ShiftInput, jump_gear};
use crate::model::track::Track;
use crate::model::vehicle::{acceleration_of, integrate_of, road_load_of, time_to_cover_of};

/// Below this, A, a lagged demand whose driver has released it is zero (robust lanes only).
const LAG_RELEASED_A: f64 = 1e-3;

/// The per-lane constants of [`Lane`] over a [`Real`], with the sampled car's differences as
/// masks (a nominal lane takes the nominal path in every select).
#[derive(Debug, Clone, Copy)]
pub struct LaneConsts<R: Real> {
    /// ½ ρ C_d A, N/(m/s)².
    pub aero_n_per_mps2: R,
    /// C_rr m g, N.
    pub rolling_n: R,
    /// m g, N.
    pub weight_n: R,
    /// Wind along the direction of travel, m/s.
    pub wind_speed_mps: R,
    /// 1 / effective mass, 1/kg.
    pub inv_m_eff_kg: R,
    /// SOC per coulomb, 1/C.
    pub soc_per_coulomb: R,
    /// Mass, kg.
    pub mass_kg: R,
    /// The lane is a sampled car.
    pub plant: R::Mask,
    /// The sampled driver's speed offset (fraction).
    pub driver_speed_offset: R,
    /// The driver reacts with a lag.
    pub lagged: R::Mask,
    /// Gain of the driver's lag per step.
    pub lag_gain: R,
    /// The cells' resistance is scaled.
    pub rescaled: R::Mask,
    /// The cells' resistance scale.
    pub cell_resistance_scale: R,
    /// The attack has a wind.
    pub windy: R::Mask,
    /// Wind towards the east, m/s.
    pub wind_east_mps: R,
    /// Wind towards the north, m/s.
    pub wind_north_mps: R,
    /// The real breaker's fast share.
    pub fast_share: R,
    /// The real breaker's decay over one step.
    pub decay: BreakerDecay<R>,
    /// The real breaker (for a step shorter than dt).
    pub breaker: R::Of<Breaker>,
}

impl<R: Real> LaneConsts<R> {
    /// Every lane set to `lane`.
    #[inline(always)]
    pub fn splat(car: &Car, k: &Kernel, lane: &Lane) -> Self {
        let mut c = Self {
            aero_n_per_mps2: R::splat(0.0),
            rolling_n: R::splat(0.0),
            weight_n: R::splat(0.0),
            wind_speed_mps: R::splat(0.0),
            inv_m_eff_kg: R::splat(0.0),
            soc_per_coulomb: R::splat(0.0),
            mass_kg: R::splat(0.0),
            plant: R::Mask::splat(false),
            driver_speed_offset: R::splat(0.0),
            lagged: R::Mask::splat(false),
            lag_gain: R::splat(1.0),
            rescaled: R::Mask::splat(false),
            cell_resistance_scale: R::splat(1.0),
            windy: R::Mask::splat(false),
            wind_east_mps: R::splat(0.0),
            wind_north_mps: R::splat(0.0),
            fast_share: R::splat(car.breaker.fast_share),
            decay: k.decay.splat(),
            breaker: R::splat_of(car.breaker),
        };
        for i in 0..R::LANES {
            c.set_lane(i, car, k, lane);
        }
        c
    }

    /// Sets lane `i` to `lane`.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, car: &Car, k: &Kernel, lane: &Lane) {
        let set_mask = |m: &mut R::Mask, b: bool| {
            *m = R::mask_from(|j| if j == i { b } else { m.lane(j) });
        };
        self.aero_n_per_mps2.set_lane(i, lane.road.aero_n_per_mps2);
        self.rolling_n.set_lane(i, lane.road.rolling_n);
        self.weight_n.set_lane(i, lane.road.weight_n);
        self.wind_speed_mps.set_lane(i, lane.road.wind_speed_mps);
        self.inv_m_eff_kg.set_lane(i, lane.inv_m_eff_kg);
        self.soc_per_coulomb.set_lane(i, lane.soc_per_coulomb);
        self.mass_kg.set_lane(i, lane.params.mass_kg);
        let p = lane.plant.as_ref();
        set_mask(&mut self.plant, p.is_some());
        let offset = p.map_or(0.0, |p| p.plant.driver_speed_offset);
        self.driver_speed_offset.set_lane(i, offset);
        set_mask(&mut self.lagged, p.is_some_and(|p| p.lag_gain < 1.0));
        self.lag_gain.set_lane(i, p.map_or(1.0, |p| p.lag_gain));
        let scale = p.map_or(1.0, |p| p.plant.cell_resistance_scale);
        set_mask(&mut self.rescaled, scale != 1.0);
        self.cell_resistance_scale.set_lane(i, scale);
        set_mask(&mut self.windy, p.is_some_and(|p| p.windy));
        self.wind_east_mps
            .set_lane(i, p.map_or(0.0, |p| p.plant.wind_east_mps));
        self.wind_north_mps
            .set_lane(i, p.map_or(0.0, |p| p.plant.wind_north_mps));
        let breaker = p.map_or(car.breaker, |p| p.plant.breaker);
        self.fast_share.set_lane(i, breaker.fast_share);
        self.decay.set_lane(i, p.map_or(&k.decay, |p| &p.decay));
        *R::of_mut(&mut self.breaker, i) = breaker;
    }
}

/// [`LaneState`] over a [`Real`]: one car's state, or W cars' side by side.
#[derive(Debug, Clone, Copy)]
pub struct State<R: Real> {
    pub(crate) time_s: R,
    pub(crate) distance_m: R,
    pub(crate) speed_mps: R,
    pub(crate) gear: R::Of<u32>,
    pub(crate) soc: R,
    pub(crate) breaker_fast: R,
    pub(crate) breaker_slow: R,
    pub(crate) estimate_fast: R,
    pub(crate) estimate_slow: R,
    pub(crate) lagged_demand_a: R,
    pub(crate) breaker_open: R::Mask,
    pub(crate) pid_integral_m: R,
    pub(crate) pid_prev_speed_mps: R,
    pub(crate) held_back: R::Mask,
    pub(crate) last_shift_s: R,
    pub(crate) shift_until_s: R,
    pub(crate) still_s: R,
    pub(crate) status: R::Of<LapStatus>,
    pub(crate) hints: R::Of<Hints>,
    pub(crate) battery_energy_j: R,
    pub(crate) charge_c: R,
    pub(crate) max_battery_current_a: R,
    pub(crate) max_breaker_heat: R,
    pub(crate) min_battery_voltage_v: R,
    pub(crate) shifts: R::Of<u32>,
    pub(crate) breaker_trips: R::Of<u32>,
}

impl<R: Real> State<R> {
    /// Every lane set to `st`.
    #[inline(always)]
    pub fn splat(st: &LaneState) -> Self {
        let b = |x: bool| R::Mask::splat(x);
        let t = &st.totals;
        Self {
            time_s: R::splat(st.time_s),
            distance_m: R::splat(st.distance_m),
            speed_mps: R::splat(st.speed_mps),
            gear: R::splat_of(st.gear as u32),
            soc: R::splat(st.soc),
            breaker_fast: R::splat(st.breaker.fast),
            breaker_slow: R::splat(st.breaker.slow),
            estimate_fast: R::splat(st.estimate.fast),
            estimate_slow: R::splat(st.estimate.slow),
            lagged_demand_a: R::splat(st.lagged_demand_a),
            breaker_open: b(st.breaker_open),
            pid_integral_m: R::splat(st.pid.integral_m),
            pid_prev_speed_mps: R::splat(st.pid.prev_speed_mps),
            held_back: b(st.held_back),
            last_shift_s: R::splat(st.last_shift_s),
            shift_until_s: R::splat(st.shift_until_s),
            still_s: R::splat(st.still_s),
            status: R::splat_of(st.status),
            hints: R::splat_of(st.hints),
            battery_energy_j: R::splat(t.battery_energy_j),
            charge_c: R::splat(t.charge_c),
            max_battery_current_a: R::splat(t.max_battery_current_a),
            max_breaker_heat: R::splat(t.max_breaker_heat),
            min_battery_voltage_v: R::splat(t.min_battery_voltage_v),
            shifts: R::splat_of(t.shifts),
            breaker_trips: R::splat_of(t.breaker_trips),
        }
    }

    /// Sets lane `i` to `st`.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, st: &LaneState) {
        let one = Self::splat(st);
        let m = R::mask_from(|j| j == i);
        macro_rules! real {
            ($($f:ident),*) => { $(self.$f = R::select(m, one.$f, self.$f);)* };
        }
        real!(
            time_s,
            distance_m,
            speed_mps,
            soc,
            breaker_fast,
            breaker_slow,
            estimate_fast,
            estimate_slow,
            lagged_demand_a,
            pid_integral_m,
            pid_prev_speed_mps,
            last_shift_s,
            shift_until_s,
            still_s,
            battery_energy_j,
            charge_c,
            max_battery_current_a,
            max_breaker_heat,
            min_battery_voltage_v
        );
        self.breaker_open = (m & one.breaker_open) | (!m & self.breaker_open);
        self.held_back = (m & one.held_back) | (!m & self.held_back);
        *R::of_mut(&mut self.gear, i) = st.gear as u32;
        *R::of_mut(&mut self.status, i) = st.status;
        *R::of_mut(&mut self.hints, i) = st.hints;
        *R::of_mut(&mut self.shifts, i) = st.totals.shifts;
        *R::of_mut(&mut self.breaker_trips, i) = st.totals.breaker_trips;
    }

    /// Lane `i` as a [`LaneState`].
    #[inline(always)]
    pub fn lane(&self, i: usize) -> LaneState {
        LaneState {
            time_s: self.time_s.lane(i),
            distance_m: self.distance_m.lane(i),
            speed_mps: self.speed_mps.lane(i),
            gear: R::of(&self.gear, i) as usize,
            soc: self.soc.lane(i),
            breaker: BreakerState {
                fast: self.breaker_fast.lane(i),
                slow: self.breaker_slow.lane(i),
            },
            estimate: BreakerState {
                fast: self.estimate_fast.lane(i),
                slow: self.estimate_slow.lane(i),
            },
            lagged_demand_a: self.lagged_demand_a.lane(i),
            breaker_open: self.breaker_open.lane(i),
            pid: PidState {
                integral_m: self.pid_integral_m.lane(i),
                prev_speed_mps: self.pid_prev_speed_mps.lane(i),
            },
            held_back: self.held_back.lane(i),
            last_shift_s: self.last_shift_s.lane(i),
            shift_until_s: self.shift_until_s.lane(i),
            still_s: self.still_s.lane(i),
            status: R::of(&self.status, i),
            hints: R::of(&self.hints, i),
            totals: Totals {
                battery_energy_j: self.battery_energy_j.lane(i),
                charge_c: self.charge_c.lane(i),
                max_battery_current_a: self.max_battery_current_a.lane(i),
                max_breaker_heat: self.max_breaker_heat.lane(i),
                min_battery_voltage_v: self.min_battery_voltage_v.lane(i),
                shifts: R::of(&self.shifts, i),
                breaker_trips: R::of(&self.breaker_trips, i),
            },
        }
    }
}

/// What one step computed, per lane (the scalar step turns it into its report).
#[derive(Debug, Clone, Copy)]
pub struct Computed<R: Real> {
    pub(crate) target_mps: R,
    pub(crate) demand_a: R,
    pub(crate) elec: Delivery<R>,
    pub(crate) motor_speed_rpm: R,
    pub(crate) motor_torque_nm: R,
    pub(crate) tractive_n: R,
    pub(crate) brake_n: R,
    pub(crate) load: (R, R, R),
    pub(crate) road: [R; 4],
    pub(crate) accel_mps2: R,
    pub(crate) h_s: R,
    pub(crate) dx_m: R,
    pub(crate) breaker_heat: R,
    pub(crate) cutoff: R::Mask,
}

/// Advances every lane of `st` whose status is `Running` by one step; the others are left as
/// they are. `strategy` holds each lane's strategy.
#[inline(always)]
pub fn advance<R: Real, L: LapStrategy + Copy>(
    car: &Car,
    track: &Track,
    k: &Kernel,
    lane: &LaneConsts<R>,
    strategy: &R::Of<L>,
    st: &mut State<R>,
) -> Computed<R> {
    let zero = R::splat(0.0);
    let active = R::mask_from(|i| R::of(&st.status, i) == LapStatus::Running);
    let dt = k.dt_s;
    let s = st.distance_m;
    let v = st.speed_mps;

    // Lookups, lane by lane: the road, the strategy's target and cap, the pack. Each lane's
    // values go to an array, loaded into a register once.
    let zero_of = R::splat_of(0.0);
    let mut road_of = [zero_of; 4];
    let (mut target_of, mut cap_of, mut ocv_of, mut resistance_of) =
        (zero_of, zero_of, zero_of, zero_of);
    let (s_of, soc_of) = (s.to_of(), st.soc.to_of());
    for i in 0..R::LANES {
        let hints = R::of_mut(&mut st.hints, i);
        let si = R::of(&s_of, i);
        let (point, segment) = track.at_from(hints.track as usize, si);
        hints.track = segment as u32;
        *R::of_mut(&mut road_of[0], i) = point.elevation_m;
        *R::of_mut(&mut road_of[1], i) = point.sin_grade;
        *R::of_mut(&mut road_of[2], i) = point.cos_grade;
        *R::of_mut(&mut road_of[3], i) = point.speed_limit_mps;
        let l = R::of(strategy, i);
        let (target, segment) = l.target_speed_from(hints.target as usize, si);
        hints.target = segment as u32;
        *R::of_mut(&mut target_of, i) = target;
        let (cap, segment) = l.battery_current_cap_from(hints.cap as usize, si);
        hints.cap = segment as u32;
        *R::of_mut(&mut cap_of, i) = cap.unwrap_or(car.controller.battery_current_limit_a);
        let ((ocv, r), segment) = car.battery.cell_near(hints.soc as usize, R::of(&soc_of, i));
        hints.soc = segment as u32;
        *R::of_mut(&mut ocv_of, i) = ocv;
        *R::of_mut(&mut resistance_of, i) = r;
    }
    let road = road_of.map(|x| R::from_of(&x));
    let [_, sin_grade, cos_grade, envelope] = road;
    let strategy_target = R::from_of(&target_of);
    let strategy_cap = R::from_of(&cap_of);
    let (ocv, resistance) = car
        .battery
        .pack_of((R::from_of(&ocv_of), R::from_of(&resistance_of)));

    // Driver: target speed, capped by the cornering envelope; PID → current demand.
    let mut target = strategy_target.min(envelope);
    target = R::select(
        lane.plant,
        target * (lane.driver_speed_offset + 1.0),
        target,
    );
    let (mut integral, mut prev) = (st.pid_integral_m, st.pid_prev_speed_mps);
    let mut demand = car.driver.demand_of(
        &mut integral,
        &mut prev,
        target,
        v,
        k.inv_dt,
        dt,
        st.held_back,
    );
    let lag0 = st.lagged_demand_a;
    let mut lag = lag0 + (demand - lag0) * lane.lag_gain;
    // A released lag decays geometrically and never reaches zero by itself: below a
    // milliampere it is zero, so that a coasting lane takes the controller's no-demand path.
    let released = demand.le(zero) & lag.abs().lt(R::splat(LAG_RELEASED_A));
    lag = R::select(released, zero, lag);
    let lag = R::select(lane.lagged, lag, lag0);
    demand = R::select(lane.lagged, lag, demand);

    // Gear: the policy proposes, the timing rules dispose.
    let gears = &car.gears;
    let rpm_in = |gear: &R::Of<u32>| v * R::from_fn(|i| gears.rpm_per_mps[R::of(gear, i) as usize]);
    let rpm_before = rpm_in(&st.gear);
    let interval = (st.time_s - st.last_shift_s).ge(R::splat(car.shift_timing.min_interval_s));
    let may_shift = active & interval;
    let mut gear = st.gear;
    let mut shifts = st.shifts;
    let rpm_before_of = rpm_before.to_of();
    let mut shifted_of: R::Of<bool> = R::splat_of(false);
    for i in 0..R::LANES {
        if !may_shift.lane(i) {
            continue;
        }
        let now = R::of(&gear, i) as usize;
        let (lane_strategy, rpm, distance_m) = (
            R::of(strategy, i),
            R::of(&rpm_before_of, i),
            R::of(&s_of, i),
        );
        let mut proposed = lane_strategy.propose_gear(&ShiftInput {
            gear: now,
            motor_speed_rpm: rpm,
            distance_m,
        });
        let jump = car.shift_timing.max_gears_per_shift;
        if jump > 1 && proposed != now {
            // Gear jumps: follow the proposals on in one shift (model::shift::jump_gear).
            let propose = |gear, motor_speed_rpm| {
                lane_strategy.propose_gear(&ShiftInput {
                    gear,
                    motor_speed_rpm,
                    distance_m,
                })
            };
            proposed = jump_gear(propose, &gears.rpm_per_mps, now, rpm, proposed, jump);
        }
        if proposed != now {
            *R::of_mut(&mut gear, i) = proposed as u32;
            *R::of_mut(&mut shifts, i) += 1;
            *R::of_mut(&mut shifted_of, i) = true;
        }
    }
    let shifted = R::mask_from(|i| R::of(&shifted_of, i));
    let last_shift = R::select(shifted, st.time_s, st.last_shift_s);
    let shift_until = R::select(
        shifted,
        st.time_s + car.shift_timing.duration_s,
        st.shift_until_s,
    );
    let rpm = rpm_in(&gear);
    let omega = rpm * RPM_TO_RAD_PER_S;

    // Controller and motor.
    let extra = car.battery.extra_resistance_ohm;
    let resistance = R::select(
        lane.rescaled,
        (resistance - extra) * lane.cell_resistance_scale + extra,
        resistance,
    );
    let drive = !st.breaker_open & st.time_s.ge(shift_until);
    // The controller's limiters: low-voltage cutback (on the measured voltage) and the I²t
    // limiter on its model of the nominal breaker.
    let mut cap = car
        .controller
        .cap_for_voltage_of(ocv, resistance, strategy_cap);
    if let Some(limit) = car.controller.breaker_heat_limit {
        let fast = R::select(lane.plant, st.estimate_fast, st.breaker_fast);
        let slow = R::select(lane.plant, st.estimate_slow, st.breaker_slow);
        cap = car
            .breaker
            .cap_for_heat_of(fast, slow, limit, &k.decay, cap * k.inv_strings)
            / k.inv_strings;
    }
    let delivered = car
        .controller
        .deliver_of(&car.motor, ocv, resistance, demand, omega, cap);
    let elec = Delivery::select(drive, &delivered, &Delivery::idle(ocv, zero));
    // The hub's freewheel passes only positive torque.
    let (current_of, rpm_of) = (elec.motor_current_a.to_of(), rpm.to_of());
    let mut torque_of = zero_of;
    for i in 0..R::LANES {
        let current = R::of(&current_of, i);
        if current > 0.0 {
            let hints = R::of_mut(&mut st.hints, i);
            let hint = (hints.motor_current as usize, hints.motor_speed as usize);
            let (torque, (a, b)) = car.motor.torque_near_nm(hint, current, R::of(&rpm_of, i));
            hints.motor_current = a as u32;
            hints.motor_speed = b as u32;
            *R::of_mut(&mut torque_of, i) = crate::model::num::max(torque, 0.0);
        }
    }
    let torque = R::from_of(&torque_of);
    let tractive = torque * R::from_fn(|i| gears.force_per_nm[R::of(&gear, i) as usize]);
    let cutoff = active
        & (elec
            .battery_voltage_v
            .lt(R::splat(car.battery.cutoff_voltage_v))
            | st.soc.le(zero));

    // Forces and motion.
    let mut wind = lane.wind_speed_mps;
    if lane.windy.any() {
        // The wind's component along the track's heading (positive: a tail wind).
        let along = R::from_fn(|i| {
            let [east, north] = track.heading(R::of(&st.hints, i).track as usize);
            lane.wind_east_mps.lane(i) * east + lane.wind_north_mps.lane(i) * north
        });
        wind = R::select(lane.windy, wind + along, wind);
    }
    let load = road_load_of(
        lane.aero_n_per_mps2,
        lane.rolling_n,
        lane.weight_n,
        wind,
        v,
        sin_grade,
        cos_grade,
    );
    let brake = R::select(
        v.gt(envelope),
        lane.mass_kg
            * ((v - envelope) * k.inv_brake_response).min(R::splat(car.brakes.max_decel_mps2)),
        zero,
    );
    let a = acceleration_of(lane.inv_m_eff_kg, v, tractive, brake, load);
    let (dx, v1, _) = integrate_of(v, a, R::splat(dt));
    let to_go = R::splat(k.lap_distance_m) - s;
    let finished = dx.ge(to_go);
    let h_finish = time_to_cover_of(v, a, to_go);
    let h = R::select(finished, h_finish, R::splat(dt));
    let dx = R::select(finished, to_go, dx);
    let v1 = R::select(finished, v + a * h_finish, v1);
    // No NaN or infinity leaves the kernel: such a step ends the lap before it changes the state.
    let i_b = elec.battery_current_a;
    let v_b = elec.battery_voltage_v;
    let finite = a.is_finite()
        & (load.0 + load.2 + load.1).is_finite()
        & v1.is_finite()
        & dx.is_finite()
        & h.is_finite()
        & i_b.is_finite()
        & v_b.is_finite();
    let failed = active & !cutoff & !finite;
    let ok = active & !cutoff & finite;

    // What the step decided before the cut-off and finiteness checks holds for every running lane.
    st.pid_integral_m = R::select(active, integral, st.pid_integral_m);
    st.pid_prev_speed_mps = R::select(active, prev, st.pid_prev_speed_mps);
    st.lagged_demand_a = R::select(active, lag, st.lagged_demand_a);
    st.gear = gear;
    st.shifts = shifts;
    st.last_shift_s = last_shift;
    st.shift_until_s = shift_until;
    st.held_back = (active & elec.limited) | (!active & st.held_back);

    // Electrical integration over the time the step covered.
    st.battery_energy_j = R::select(ok, st.battery_energy_j + v_b * i_b * h, st.battery_energy_j);
    st.charge_c = R::select(ok, st.charge_c + i_b * h, st.charge_c);
    st.max_battery_current_a = R::select(
        ok,
        st.max_battery_current_a.max(i_b),
        st.max_battery_current_a,
    );
    st.min_battery_voltage_v = R::select(
        ok,
        st.min_battery_voltage_v.min(v_b),
        st.min_battery_voltage_v,
    );
    // The SOC stops at its physical floor; the cut-off check of the next step ends the lap.
    let soc = (st.soc - i_b * h * lane.soc_per_coulomb).max(zero);
    st.soc = R::select(ok, soc, st.soc);

    // Breaker: each string carries its share of the current. The real breaker heats by its own
    // constants; the controller's model (sampled cars only) by the nominal ones.
    let string_current = i_b * k.inv_strings;
    let mut nominal_decay: BreakerDecay<R> = k.decay.splat();
    let mut real_decay = lane.decay;
    let partial = ok & !h.eq(R::splat(dt));
    if partial.any() {
        for i in (0..R::LANES).filter(|&i| partial.lane(i)) {
            let hi = h.lane(i);
            nominal_decay.set_lane(i, &car.breaker.decay(hi));
            real_decay.set_lane(i, &R::of(&lane.breaker, i).decay(hi));
        }
    }
    let (mut fast, mut slow) = (st.breaker_fast, st.breaker_slow);
    let heat = heat_of(
        lane.fast_share,
        &mut fast,
        &mut slow,
        string_current,
        &real_decay,
    );
    st.breaker_fast = R::select(ok, fast, st.breaker_fast);
    st.breaker_slow = R::select(ok, slow, st.breaker_slow);
    let (mut fast, mut slow) = (st.estimate_fast, st.estimate_slow);
    let nominal_share = R::splat(car.breaker.fast_share);
    heat_of(
        nominal_share,
        &mut fast,
        &mut slow,
        string_current,
        &nominal_decay,
    );
    let plant_ok = ok & lane.plant;
    st.estimate_fast = R::select(plant_ok, fast, st.estimate_fast);
    st.estimate_slow = R::select(plant_ok, slow, st.estimate_slow);
    st.max_breaker_heat = R::select(ok, st.max_breaker_heat.max(heat), st.max_breaker_heat);
    let open = st.breaker_open;
    let trip = ok & !open & heat.ge(R::splat(1.0));
    let resets = car.breaker.on_trip == TripAction::Reset;
    let reset =
        ok & open & R::Mask::splat(resets) & heat.lt(R::splat(car.breaker.reset_heat_fraction));
    st.breaker_open = trip | (open & !reset);
    let ends = R::Mask::splat(car.breaker.on_trip == TripAction::End);

    let time = st.time_s + h;
    st.time_s = R::select(ok, time, st.time_s);
    st.distance_m = R::select(ok, s + dx, st.distance_m);
    st.speed_mps = R::select(ok, v1, st.speed_mps);
    let running = ok & !finished & !(trip & ends);
    let still = R::select(v1.le(zero), st.still_s + h, zero);
    st.still_s = R::select(running, still, st.still_s);
    let stalled = running & still.ge(R::splat(k.sim.stall_time_s));
    let timed_out = running & !stalled & time.ge(R::splat(k.sim.time_limit_s));
    for i in 0..R::LANES {
        if trip.lane(i) {
            *R::of_mut(&mut st.breaker_trips, i) += 1;
        }
        let status = R::of_mut(&mut st.status, i);
        if cutoff.lane(i) {
            *status = LapStatus::BatteryCutoff;
        } else if failed.lane(i) {
            *status = LapStatus::NumericalFailure;
        } else if ok.lane(i) {
            *status = if finished.lane(i) {
                LapStatus::Finished
            } else if (trip & ends).lane(i) {
                LapStatus::BreakerTripped
            } else if stalled.lane(i) {
                LapStatus::Stalled
            } else if timed_out.lane(i) {
                LapStatus::TimeLimit
            } else {
                LapStatus::Running
            };
        }
    }
    Computed {
        target_mps: target,
        demand_a: demand,
        elec,
        motor_speed_rpm: rpm,
        motor_torque_nm: torque,
        tractive_n: tractive,
        brake_n: brake,
        load,
        road,
        accel_mps2: a,
        h_s: h,
        dx_m: dx,
        breaker_heat: heat,
        cutoff,
    }
}
