//! The step's physics, written once over a [`Real`]: `f64` for the scalar reference (one car),
//! [`crate::model::real::Lanes`] for the SIMD batch (W cars, one per lane).
//!
//! Every branch on a car's values is a mask and a select: each lane computes both sides and
//! keeps its own, so a lane computes the very bits the scalar step computes (the scalar step is
//! this function at `R = f64`). What stays lane by lane are the table lookups (track, strategy
//! profiles, cell table, motor map: a hinted search and one record per lane, the kernel's
//! gathers), the shift policy (a strategy's own code) and the lap statuses.

use super::lanes::{LaneConsts, State};
use super::{Kernel, LapStatus, LapStrategy, ShiftHold};
use crate::model::Car;
use crate::model::breaker::{BreakerDecay, TripAction, heat_of};
use crate::model::controller::Delivery;
use crate::model::motor::RPM_TO_RAD_PER_S;
use crate::model::real::{Mask, Real, true_lanes};
use crate::model::shift::{ShiftInput, jump_gear};
use crate::model::track::Track;
use crate::model::vehicle::{acceleration_of, integrate_of, road_load_of, time_to_cover_of};

/// Below this, A, a lagged demand whose driver has released it is zero (robust lanes only).
const LAG_RELEASED_A: f64 = 1e-3;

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
    let active = st.running;
    let dt = k.dt_s;
    let s = st.distance_m;
    let v = st.speed_mps;

    // Lookups: each lane's cached segment gives the value with vector arithmetic; only the
    // lanes whose query left their segment look it up again, lane by lane (model::lookup).
    let hints = &mut st.hints;
    let road = st.cache.road.lookup(s, |i, x| {
        let h = R::of_mut(hints, i);
        let (piece, segment) = track.piece_from(h.track as usize, x);
        h.track = segment as u32;
        piece
    });
    let [_, sin_grade, cos_grade, envelope] = road;
    let [strategy_target] = st.cache.target.lookup(s, |i, x| {
        let h = R::of_mut(hints, i);
        let (piece, segment) = R::of(strategy, i).target_speed_piece(h.target as usize, x);
        h.target = segment as u32;
        piece
    });
    let default_cap = car.controller.battery_current_limit_a;
    let [strategy_cap] = st.cache.cap.lookup(s, |i, x| {
        let h = R::of_mut(hints, i);
        let l = R::of(strategy, i);
        let (piece, segment) = l.battery_current_cap_piece(h.cap as usize, x, default_cap);
        h.cap = segment as u32;
        piece
    });
    let [cell_ocv, cell_resistance] = st.cache.cell.lookup(st.soc, |i, x| {
        let h = R::of_mut(hints, i);
        let (piece, segment) = car.battery.cell_piece_near(h.soc as usize, x);
        h.soc = segment as u32;
        piece
    });
    let (ocv, resistance) = car.battery.pack_of((cell_ocv, cell_resistance));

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
    // The sampled car's paths below are computed only when a lane needs them (`any`): a lane
    // without them keeps its own side of the select, so skipping them changes no bit.
    let lag0 = st.lagged_demand_a;
    let mut lag = lag0;
    if lane.lagged.any() {
        let lagged = lag0 + (demand - lag0) * lane.lag_gain;
        // A released lag decays geometrically and never reaches zero by itself: below a
        // milliampere it is zero, so that a coasting lane takes the controller's no-demand path.
        let released = demand.le(zero) & lagged.abs().lt(R::splat(LAG_RELEASED_A));
        let lagged = R::select(released, zero, lagged);
        lag = R::select(lane.lagged, lagged, lag0);
        demand = R::select(lane.lagged, lag, demand);
    }

    // Gear: the policy proposes, the timing rules dispose. Each lane's gear factors are cached
    // (refreshed where its gear changed), and so is the band of motor speeds in which its policy
    // holds the gear (`LapStrategy::shift_hold`): a lane inside it is not asked.
    let gears = &car.gears;
    let gc = &mut st.cache.gear;
    let stale = !gc.ok;
    if stale.any() {
        for i in true_lanes(stale) {
            gc.set_gear(i, gears, R::of(&st.gear, i) as usize);
        }
        gc.ok = R::Mask::splat(true);
    }
    let rpm_before = v * gc.rpm_per_mps;
    let interval = (st.time_s - st.last_shift_s).ge(R::splat(car.shift_timing.min_interval_s));
    let may_shift = active & interval;
    let unknown = may_shift & !(s.ge(gc.from_m) & s.lt(gc.to_m));
    if unknown.any() {
        for i in true_lanes(unknown) {
            let now = R::of(&st.gear, i) as usize;
            let hold = R::of(strategy, i).shift_hold(now, s.lane(i));
            gc.set_hold(i, &hold.unwrap_or(ShiftHold::NONE));
        }
    }
    let holds = rpm_before.ge(gc.low_rpm) & rpm_before.le(gc.high_rpm);
    let mut gear = st.gear;
    let mut shifts = st.shifts;
    let mut shifted_of: R::Of<bool> = R::splat_of(false);
    for i in true_lanes(may_shift & !holds) {
        let now = R::of(&gear, i) as usize;
        let (lane_strategy, rpm, distance_m) = (R::of(strategy, i), rpm_before.lane(i), s.lane(i));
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
            gc.set_gear(i, gears, proposed);
        }
    }
    let (rpm_per_mps, force_per_nm) = (gc.rpm_per_mps, gc.force_per_nm);
    let shifted = R::mask_from(|i| R::of(&shifted_of, i));
    let last_shift = R::select(shifted, st.time_s, st.last_shift_s);
    let shift_until = R::select(
        shifted,
        st.time_s + car.shift_timing.duration_s,
        st.shift_until_s,
    );
    let rpm = v * rpm_per_mps;
    let omega = rpm * RPM_TO_RAD_PER_S;

    // Controller and motor.
    let extra = car.battery.extra_resistance_ohm;
    let mut resistance = resistance;
    if lane.rescaled.any() {
        resistance = R::select(
            lane.rescaled,
            (resistance - extra) * lane.cell_resistance_scale + extra,
            resistance,
        );
    }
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
    // The hub's freewheel passes only positive torque; the map is read where the motor pulls.
    let pulling = elec.motor_current_a.gt(zero);
    let hints = &mut st.hints;
    let map = st
        .cache
        .motor
        .lookup_where(pulling, elec.motor_current_a, rpm, |i, current, rpm| {
            let h = R::of_mut(hints, i);
            let hint = (h.motor_current as usize, h.motor_speed as usize);
            let (piece, (a, b)) = car.motor.torque_piece_near(hint, current, rpm);
            h.motor_current = a as u32;
            h.motor_speed = b as u32;
            piece
        });
    let torque = R::select(pulling, map.max(zero), zero);
    let tractive = torque * force_per_nm;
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
    let (mut h, mut dx, mut v1) = (R::splat(dt), dx, v1);
    if finished.any() {
        // The finish line inside the step (a lap's last step only).
        let h_finish = time_to_cover_of(v, a, to_go);
        h = R::select(finished, h_finish, h);
        dx = R::select(finished, to_go, dx);
        v1 = R::select(finished, v + a * h_finish, v1);
    }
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
    let plant_ok = ok & lane.plant;
    if plant_ok.any() {
        let (mut fast, mut slow) = (st.estimate_fast, st.estimate_slow);
        let nominal_share = R::splat(car.breaker.fast_share);
        heat_of(
            nominal_share,
            &mut fast,
            &mut slow,
            string_current,
            &nominal_decay,
        );
        st.estimate_fast = R::select(plant_ok, fast, st.estimate_fast);
        st.estimate_slow = R::select(plant_ok, slow, st.estimate_slow);
    }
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
    // A lane whose lap goes on keeps its status (`Running`): only an ending or a trip is written.
    let ends_lap = cutoff | failed | (ok & !(running & !stalled & !timed_out));
    st.running = active & !ends_lap;
    if (ends_lap | trip).any() {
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
