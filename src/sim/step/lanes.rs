//! The step kernel's state and per-lane constants over a [`Real`]: [`State`] (the fields of
//! [`LaneState`], one car's or W cars' side by side) and [`LaneConsts`] (what a lane's [`Lane`]
//! gives the step, with a sampled car's differences as masks). Loading and storing a lane are
//! here; the physics is in [`super::kernel`].

use super::{Hints, Kernel, Lane, LaneState, LapStatus, Totals};
use crate::model::Car;
use crate::model::breaker::{Breaker, BreakerDecay, BreakerState};
use crate::model::driver::PidState;
use crate::model::lookup::{Cached, Cached2};
use crate::model::real::{Mask, Real};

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
    /// `status` is `Running`.
    pub(crate) running: R::Mask,
    pub(crate) hints: R::Of<Hints>,
    pub(crate) battery_energy_j: R,
    pub(crate) charge_c: R,
    pub(crate) max_battery_current_a: R,
    pub(crate) max_breaker_heat: R,
    pub(crate) min_battery_voltage_v: R,
    pub(crate) shifts: R::Of<u32>,
    pub(crate) breaker_trips: R::Of<u32>,
    /// The lookups' current segments (not part of the physical state, like the hints: a lane
    /// loaded from a [`LaneState`] starts with none, and its first step looks each one up).
    pub(crate) cache: Caches<R>,
}

/// Each lane's cached segment of every 1-D lookup of the step ([`Cached`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Caches<R: Real> {
    /// The road by distance: elevation, sin θ, cos θ, cornering envelope.
    pub road: Cached<R, 4>,
    /// The strategy's target speed by distance.
    pub target: Cached<R, 1>,
    /// The strategy's battery-current cap by distance (or the controller's default).
    pub cap: Cached<R, 1>,
    /// The cell's OCV and resistance by SOC.
    pub cell: Cached<R, 2>,
    /// The motor's torque map by current and speed.
    pub motor: Cached2<R>,
    /// The gear's factors and where the shift policy holds it.
    pub gear: GearCache<R>,
}

/// Each lane's gear factors ([`crate::model::drivetrain::GearTable`]) and the
/// [`super::ShiftHold`] of its shift policy in that gear.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GearCache<R: Real> {
    /// The factors below are those of the lane's gear.
    pub ok: R::Mask,
    /// Motor rpm per m/s.
    pub rpm_per_mps: R,
    /// Force at the wheel per motor N·m, N/(N·m).
    pub force_per_nm: R,
    /// The hold's band, rpm.
    pub low_rpm: R,
    /// See `low_rpm`.
    pub high_rpm: R,
    /// The hold's stretch, m (NaN: no hold known).
    pub from_m: R,
    /// See `from_m`.
    pub to_m: R,
}

impl<R: Real> GearCache<R> {
    #[inline(always)]
    fn empty() -> Self {
        let nan = R::splat(f64::NAN);
        Self {
            ok: R::Mask::splat(false),
            rpm_per_mps: nan,
            force_per_nm: nan,
            low_rpm: nan,
            high_rpm: nan,
            from_m: nan,
            to_m: nan,
        }
    }

    /// Lane `i`'s gear is `gear` (factors from `gears`); its hold is not known.
    #[inline(always)]
    pub fn set_gear(&mut self, i: usize, gears: &crate::model::drivetrain::GearTable, gear: usize) {
        self.rpm_per_mps.set_lane(i, gears.rpm_per_mps[gear]);
        self.force_per_nm.set_lane(i, gears.force_per_nm[gear]);
        self.from_m.set_lane(i, f64::NAN);
    }

    /// Lane `i`'s hold.
    #[inline(always)]
    pub fn set_hold(&mut self, i: usize, h: &super::ShiftHold) {
        self.low_rpm.set_lane(i, h.low_rpm);
        self.high_rpm.set_lane(i, h.high_rpm);
        self.from_m.set_lane(i, h.from_m);
        self.to_m.set_lane(i, h.to_m);
    }

    #[inline(always)]
    fn clear_lane(&mut self, i: usize) {
        let ok = self.ok;
        self.ok = R::mask_from(|j| j != i && ok.lane(j));
        self.from_m.set_lane(i, f64::NAN);
    }
}

impl<R: Real> Caches<R> {
    #[inline(always)]
    fn empty() -> Self {
        Self {
            road: Cached::empty(),
            target: Cached::empty(),
            cap: Cached::empty(),
            cell: Cached::empty(),
            motor: Cached2::empty(),
            gear: GearCache::empty(),
        }
    }

    #[inline(always)]
    fn clear_lane(&mut self, i: usize) {
        self.road.clear_lane(i);
        self.target.clear_lane(i);
        self.cap.clear_lane(i);
        self.cell.clear_lane(i);
        self.motor.clear_lane(i);
        self.gear.clear_lane(i);
    }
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
            running: b(st.status == LapStatus::Running),
            hints: R::splat_of(st.hints),
            battery_energy_j: R::splat(t.battery_energy_j),
            charge_c: R::splat(t.charge_c),
            max_battery_current_a: R::splat(t.max_battery_current_a),
            max_breaker_heat: R::splat(t.max_breaker_heat),
            min_battery_voltage_v: R::splat(t.min_battery_voltage_v),
            shifts: R::splat_of(t.shifts),
            breaker_trips: R::splat_of(t.breaker_trips),
            cache: Caches::empty(),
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
        self.running = (m & one.running) | (!m & self.running);
        *R::of_mut(&mut self.gear, i) = st.gear as u32;
        *R::of_mut(&mut self.status, i) = st.status;
        *R::of_mut(&mut self.hints, i) = st.hints;
        *R::of_mut(&mut self.shifts, i) = st.totals.shifts;
        *R::of_mut(&mut self.breaker_trips, i) = st.totals.breaker_trips;
        self.cache.clear_lane(i);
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
