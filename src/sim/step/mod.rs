//! The one step kernel shared by the scalar and the batch simulators.
//!
//! **Integrator.** A fixed step `h` (default 0.05 s) with the forces held constant over the step
//! and the constant-acceleration update `v₁ = v₀ + a h`, `x₁ = x₀ + ½(v₀ + v₁) h`. Why: the
//! dynamics are not stiff (the slowest-to-fastest time constants are the car's coast-down,
//! minutes, and the PID loop, seconds, both ≫ h); the driver, controller and gear hub act in
//! discrete steps anyway; and with forces held over the step the work of the net force equals the
//! change of kinetic energy exactly, so the lap's energy balance closes to the quadrature of the
//! electrical side alone (first order in h, measured in the tests). The breaker's thermal nodes
//! use their exact exponential update for a current held over the step. The finish line is placed
//! inside the last step by solving `v t + ½ a t² = d` for the exact lap time.

pub mod kernel;
pub mod lanes;

pub use kernel::advance;
pub use lanes::{LaneConsts, State};

use crate::model::Car;
use crate::model::breaker::{BreakerDecay, BreakerState};
use crate::model::controller::Electrical;
use crate::model::driver::PidState;
use crate::model::lookup::Piece;
use crate::model::plant::PlantLane;
use crate::model::profile::Profile;
use crate::model::shift::{ShiftInput, ShiftPolicy};
use crate::model::track::{Track, TrackPoint};
use crate::model::vehicle::{RoadLoad, RoadLoadCoefficients, VehicleParams};

/// How a lap ended (or that it has not yet).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum LapStatus {
    /// Still going.
    #[default]
    Running,
    /// Crossed the line.
    Finished,
    /// Terminal voltage fell below the cut-off (or the pack is empty).
    BatteryCutoff,
    /// The breaker tripped and the scenario ends the attack on a trip.
    BreakerTripped,
    /// Stood still for longer than the stall time (could not climb, or coasted to a stop).
    Stalled,
    /// The time limit passed.
    TimeLimit,
    /// The state would have gone non-finite (an input far outside what the model was made
    /// for): the lap ends at the last finite state, which is what the results show.
    NumericalFailure,
}

impl LapStatus {
    /// Short name as written in results.
    pub fn as_str(&self) -> &'static str {
        match self {
            LapStatus::Running => "running",
            LapStatus::Finished => "finished",
            LapStatus::BatteryCutoff => "battery_cutoff",
            LapStatus::BreakerTripped => "breaker_tripped",
            LapStatus::Stalled => "stalled",
            LapStatus::TimeLimit => "time_limit",
            LapStatus::NumericalFailure => "numerical_failure",
        }
    }
}

/// What the driver does on one lap: a target speed, an optional battery-current cap (allowing
/// pulse-and-glide), and a shift strategy.
#[derive(Debug, Clone, PartialEq)]
pub struct Strategy<S> {
    /// Target speed by distance, m/s.
    pub target_speed_mps: Profile,
    /// Battery-current cap by distance, A; it replaces the controller's default battery-current
    /// limit (`None`: that default, normally the breaker's rating).
    pub battery_current_cap_a: Option<Profile>,
    /// Gear-shift strategy.
    pub shift: S,
}

/// What a simulator asks of a strategy at each step. The owned [`Strategy`] implements it, and
/// so does the batch simulator's light per-lane view over a population's shared arrays.
///
/// The `_from` forms take the profile segment where the previous query landed as a search hint
/// and return the segment they found; their value must not depend on the hint (it is the plain
/// form's value), so that a lane's results do not depend on where its hints start.
pub trait LapStrategy {
    /// Target speed at `distance_m`, m/s.
    fn target_speed_mps(&self, distance_m: f64) -> f64;
    /// Battery-current cap at `distance_m`, A; `None` for the controller's default limit.
    fn battery_current_cap_a(&self, distance_m: f64) -> Option<f64>;
    /// [`LapStrategy::target_speed_mps`], searching from profile segment `hint`; returns the
    /// target, m/s, and the segment found.
    fn target_speed_from(&self, hint: usize, distance_m: f64) -> (f64, usize);
    /// [`LapStrategy::battery_current_cap_a`], searching from profile segment `hint`; returns
    /// the cap, A, and the segment found.
    fn battery_current_cap_from(&self, hint: usize, distance_m: f64) -> (Option<f64>, usize);
    /// The gear the shift strategy proposes.
    fn propose_gear(&self, input: &ShiftInput) -> usize;

    /// Where the shift policy holds gear `gear` around `distance_m`: `propose_gear` returns
    /// `gear` for every motor speed in the band and distance in the stretch of the
    /// [`ShiftHold`] (`None`: not known; the kernel then asks `propose_gear` every step).
    #[inline(always)]
    fn shift_hold(&self, gear: usize, distance_m: f64) -> Option<ShiftHold> {
        let _ = (gear, distance_m);
        None
    }

    /// [`LapStrategy::target_speed_from`] as a [`Piece`] for a lane's cache: a profile's segment
    /// (its values are the target's at every distance in its range), and the segment found. By
    /// default the target at `distance_m` only ([`Piece::once`]: looked up again each step).
    #[inline(always)]
    fn target_speed_piece(&self, hint: usize, distance_m: f64) -> (Piece<1>, usize) {
        let (v, i) = self.target_speed_from(hint, distance_m);
        (Piece::once([v]), i)
    }
    /// [`LapStrategy::battery_current_cap_from`] as a [`Piece`], with `default_a` where there is
    /// no cap (as [`LapStrategy::target_speed_piece`]).
    #[inline(always)]
    fn battery_current_cap_piece(
        &self,
        hint: usize,
        distance_m: f64,
        default_a: f64,
    ) -> (Piece<1>, usize) {
        let (v, i) = self.battery_current_cap_from(hint, distance_m);
        (Piece::once([v.unwrap_or(default_a)]), i)
    }
}

impl<T: LapStrategy + ?Sized> LapStrategy for &T {
    #[inline(always)]
    fn target_speed_mps(&self, distance_m: f64) -> f64 {
        (**self).target_speed_mps(distance_m)
    }
    #[inline(always)]
    fn battery_current_cap_a(&self, distance_m: f64) -> Option<f64> {
        (**self).battery_current_cap_a(distance_m)
    }
    #[inline(always)]
    fn target_speed_from(&self, hint: usize, distance_m: f64) -> (f64, usize) {
        (**self).target_speed_from(hint, distance_m)
    }
    #[inline(always)]
    fn battery_current_cap_from(&self, hint: usize, distance_m: f64) -> (Option<f64>, usize) {
        (**self).battery_current_cap_from(hint, distance_m)
    }
    #[inline(always)]
    fn propose_gear(&self, input: &ShiftInput) -> usize {
        (**self).propose_gear(input)
    }
    #[inline(always)]
    fn shift_hold(&self, gear: usize, distance_m: f64) -> Option<ShiftHold> {
        (**self).shift_hold(gear, distance_m)
    }
    #[inline(always)]
    fn target_speed_piece(&self, hint: usize, distance_m: f64) -> (Piece<1>, usize) {
        (**self).target_speed_piece(hint, distance_m)
    }
    #[inline(always)]
    fn battery_current_cap_piece(
        &self,
        hint: usize,
        distance_m: f64,
        default_a: f64,
    ) -> (Piece<1>, usize) {
        (**self).battery_current_cap_piece(hint, distance_m, default_a)
    }
}

impl<S: ShiftPolicy> LapStrategy for Strategy<S> {
    #[inline]
    fn target_speed_mps(&self, distance_m: f64) -> f64 {
        self.target_speed_mps.at(distance_m)
    }
    #[inline]
    fn battery_current_cap_a(&self, distance_m: f64) -> Option<f64> {
        self.battery_current_cap_a
            .as_ref()
            .map(|c| c.at(distance_m))
    }
    #[inline(always)]
    fn target_speed_from(&self, hint: usize, distance_m: f64) -> (f64, usize) {
        self.target_speed_mps.at_from(hint, distance_m)
    }
    #[inline(always)]
    fn battery_current_cap_from(&self, hint: usize, distance_m: f64) -> (Option<f64>, usize) {
        match &self.battery_current_cap_a {
            None => (None, hint),
            Some(c) => {
                let (v, i) = c.at_from(hint, distance_m);
                (Some(v), i)
            }
        }
    }
    #[inline]
    fn propose_gear(&self, input: &ShiftInput) -> usize {
        self.shift.propose(input)
    }
    #[inline(always)]
    fn target_speed_piece(&self, hint: usize, distance_m: f64) -> (Piece<1>, usize) {
        self.target_speed_mps.piece_from(hint, distance_m)
    }
    #[inline(always)]
    fn battery_current_cap_piece(
        &self,
        hint: usize,
        distance_m: f64,
        default_a: f64,
    ) -> (Piece<1>, usize) {
        match &self.battery_current_cap_a {
            None => (Piece::everywhere([default_a]), hint),
            Some(c) => c.piece_from(hint, distance_m),
        }
    }
}

/// Where a shift policy holds its gear ([`LapStrategy::shift_hold`]): at a motor speed from
/// `low_rpm` to `high_rpm` (both included) and a distance from `from_m` up to `to_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftHold {
    /// Lowest motor speed held, rpm.
    pub low_rpm: f64,
    /// Highest motor speed held, rpm.
    pub high_rpm: f64,
    /// Start of the stretch, m.
    pub from_m: f64,
    /// End of the stretch (not included), m.
    pub to_m: f64,
}

impl ShiftHold {
    /// No motor speed and no distance: the policy is asked.
    pub const NONE: ShiftHold = ShiftHold {
        low_rpm: f64::INFINITY,
        high_rpm: f64::NEG_INFINITY,
        from_m: f64::NAN,
        to_m: f64::NAN,
    };
}

/// The per-lane constants derived once from a lane's [`VehicleParams`], so that the step only
/// multiplies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lane {
    /// The parameters themselves.
    pub params: VehicleParams,
    /// Road-load coefficients.
    pub road: RoadLoadCoefficients,
    /// 1 / effective mass, 1/kg.
    pub inv_m_eff_kg: f64,
    /// 1 / (3600 · pack capacity in A·h), 1/C: SOC per coulomb.
    pub soc_per_coulomb: f64,
    /// The sampled car's physics where it differs from the nominal car (`None`: the nominal
    /// car; the controller always works from the nominal car, see [`crate::model::plant`]).
    pub plant: Option<PlantLane>,
}

impl Lane {
    /// Constants for a car with parameters `params`.
    pub fn new(car: &Car, params: &VehicleParams) -> Self {
        Self {
            params: *params,
            road: RoadLoadCoefficients::new(&car.env, params),
            inv_m_eff_kg: 1.0 / car.body.effective_mass_kg(params.mass_kg),
            soc_per_coulomb: 1.0 / (3600.0 * car.battery.pack_capacity_ah(params.cell_capacity_ah)),
            plant: None,
        }
    }
}

/// Fixed simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Time step, s.
    pub dt_s: f64,
    /// A lap ends as `TimeLimit` after this long, s.
    pub time_limit_s: f64,
    /// A lap ends as `Stalled` after standing still this long, s.
    pub stall_time_s: f64,
}

/// Running totals over a lap that the summary needs (the batch simulator keeps only these).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Totals {
    /// Battery terminal energy out, J.
    pub battery_energy_j: f64,
    /// Charge out, C.
    pub charge_c: f64,
    /// Largest battery current, A.
    pub max_battery_current_a: f64,
    /// Largest breaker heat (fraction of trip).
    pub max_breaker_heat: f64,
    /// Lowest terminal voltage, V.
    pub min_battery_voltage_v: f64,
    /// Gear shifts made.
    pub shifts: u32,
    /// Breaker trips.
    pub breaker_trips: u32,
}

/// The state of one car on one lap. `Copy` so that the batch simulator can gather and scatter it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneState {
    /// Time since the start of the lap, s.
    pub time_s: f64,
    /// Distance from the start of the lap, m.
    pub distance_m: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Gear, 0-based.
    pub gear: usize,
    /// State of charge, 0–1.
    pub soc: f64,
    /// Breaker thermal state.
    pub breaker: BreakerState,
    /// The controller's estimate of the breaker's state (its I²t model, heated by the measured
    /// current); used only by a lane with a plant (otherwise the estimate is the state itself).
    pub estimate: BreakerState,
    /// The current demand after the driver's reaction lag, A (lanes with a plant only).
    pub lagged_demand_a: f64,
    /// True while the breaker is open.
    pub breaker_open: bool,
    /// Driver memory.
    pub pid: PidState,
    /// True when the controller delivered less than the driver demanded in the last step.
    pub held_back: bool,
    /// Time of the last shift, s.
    pub last_shift_s: f64,
    /// Drive returns at this time after a shift, s.
    pub shift_until_s: f64,
    /// Time spent standing still, s.
    pub still_s: f64,
    /// Lap status.
    pub status: LapStatus,
    /// Where the last step's table lookups landed (search hints for the next step).
    pub hints: Hints,
    /// Totals.
    pub totals: Totals,
}

/// The segment of each table where the lane's previous lookup landed, where the next lookup
/// starts its search: the track profile and the strategy's profiles by distance (the car moves
/// forward a fraction of a segment per step), the cell table by SOC and the motor map by current
/// and speed (they move by a fraction of a segment per step but for a shift or a change of
/// drive).
///
/// **Hints never change a result.** Each hinted lookup ([`Axis::locate_from`],
/// [`Axis::locate_near`]) accepts its hint only when the query lies in the very segment a search
/// from scratch finds, and otherwise searches from scratch; the value is then computed by the
/// same expression. So a lane's results are the same bits whatever its hints hold — hints are
/// not part of the physical state, the batch simulator does not store them between runs, and a
/// state loaded with [`Hints::default`] continues exactly.
///
/// [`Axis::locate_from`]: crate::model::table::Axis::locate_from
/// [`Axis::locate_near`]: crate::model::table::Axis::locate_near
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Hints {
    /// Track profile segment.
    pub track: u32,
    /// Target-speed profile segment.
    pub target: u32,
    /// Current-cap profile segment.
    pub cap: u32,
    /// Cell table segment (by SOC).
    pub soc: u32,
    /// Motor map segment along the current axis.
    pub motor_current: u32,
    /// Motor map segment along the speed axis.
    pub motor_speed: u32,
}

/// How a lap starts: the battery and breaker state carried in, and the speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LapStart {
    /// SOC at the start, 0–1.
    pub soc: f64,
    /// Breaker thermal state at the start.
    pub breaker: BreakerState,
    /// Speed at the start, m/s (0 = standing start).
    pub speed_mps: f64,
}

/// Constants of the kernel for one step length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernel {
    /// Step, s.
    pub dt_s: f64,
    /// 1 / step, 1/s.
    pub inv_dt: f64,
    /// Breaker decay over one step.
    pub decay: BreakerDecay,
    /// 1 / strings in parallel (each string's breaker carries its share).
    pub inv_strings: f64,
    /// 1 / brake response time, 1/s.
    pub inv_brake_response: f64,
    /// Lap distance, m.
    pub lap_distance_m: f64,
    /// Settings.
    pub sim: SimSettings,
}

impl Kernel {
    /// Constants for a car, its track and the settings; the lap is the full track.
    pub fn new(car: &Car, track: &Track, sim: SimSettings) -> Self {
        Self {
            dt_s: sim.dt_s,
            inv_dt: 1.0 / sim.dt_s,
            decay: car.breaker.decay(sim.dt_s),
            inv_strings: 1.0 / car.battery.strings_in_parallel as f64,
            inv_brake_response: 1.0 / car.brakes.response_time_s,
            lap_distance_m: track.length_m,
            sim,
        }
    }
}

/// What one step computed, for the trace.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepReport {
    /// Target speed after the cornering envelope, m/s.
    pub target_mps: f64,
    /// Driver's current demand, A.
    pub demand_a: f64,
    /// Electrical operating point.
    pub elec: Electrical,
    /// Motor speed, rpm.
    pub motor_speed_rpm: f64,
    /// Motor torque passed to the hub (≥ 0), N·m.
    pub motor_torque_nm: f64,
    /// Tractive force at the wheel, N.
    pub tractive_n: f64,
    /// Brake force, N.
    pub brake_n: f64,
    /// Road load.
    pub load: RoadLoad,
    /// Road at the start of the step.
    pub road: TrackPoint,
    /// Acceleration over the step, m/s².
    pub accel_mps2: f64,
    /// Time the step covered, s (shorter than dt on the finishing step).
    pub h_s: f64,
    /// Distance the step covered, m.
    pub dx_m: f64,
    /// Gear during the step, 0-based.
    pub gear: usize,
    /// Breaker heat after the step (fraction of trip).
    pub breaker_heat: f64,
}

/// The gear a shift policy settles on for a car at `speed_mps` at `distance_m`, starting from
/// the lowest gear (used for a flying start).
pub fn settled_gear<L: LapStrategy>(
    car: &Car,
    strategy: &L,
    speed_mps: f64,
    distance_m: f64,
) -> usize {
    let mut gear = 0;
    for _ in 0..car.gears.rpm_per_mps.len() {
        let next = strategy.propose_gear(&ShiftInput {
            gear,
            motor_speed_rpm: speed_mps * car.gears.rpm_per_mps[gear],
            distance_m,
        });
        if next <= gear {
            break;
        }
        gear = next;
    }
    gear
}

impl LaneState {
    /// The state at the start of a lap.
    pub fn start<L: LapStrategy>(car: &Car, strategy: &L, start: &LapStart) -> Self {
        let gear = settled_gear(car, strategy, start.speed_mps, 0.0);
        let pack = car.battery.pack_at(start.soc);
        let heat = car.breaker.heat_fraction(&start.breaker);
        LaneState {
            time_s: 0.0,
            distance_m: 0.0,
            speed_mps: start.speed_mps,
            gear,
            soc: start.soc,
            breaker: start.breaker,
            estimate: start.breaker,
            lagged_demand_a: 0.0,
            breaker_open: false,
            pid: PidState {
                integral_m: 0.0,
                prev_speed_mps: start.speed_mps,
            },
            held_back: false,
            last_shift_s: f64::NEG_INFINITY,
            shift_until_s: f64::NEG_INFINITY,
            still_s: 0.0,
            status: LapStatus::Running,
            hints: Hints::default(),
            totals: Totals {
                min_battery_voltage_v: pack.ocv_v,
                max_breaker_heat: heat,
                ..Totals::default()
            },
        }
    }
}

/// Advances one lane by one step. Pure: no allocation, no I/O, no `Result`; a lap that ends
/// sets `st.status`. Calling it on a lane that is not `Running` does nothing. This is the kernel
/// ([`kernel::advance`]) at `R = f64`: the batch simulator's SIMD lanes run the same function.
/// It derives the lane's constants from `lane` on every call; a loop over a lap derives them
/// once and calls [`step_with`].
#[inline]
pub fn step<L: LapStrategy>(
    car: &Car,
    track: &Track,
    k: &Kernel,
    lane: &Lane,
    strategy: &L,
    st: &mut LaneState,
) -> StepReport {
    if st.status != LapStatus::Running {
        return StepReport::default();
    }
    step_with(
        car,
        track,
        k,
        &LaneConsts::splat(car, k, lane),
        strategy,
        st,
    )
}

/// [`step`] with the lane's constants derived ahead (`LaneConsts::splat(car, k, &lane)`, once
/// per lap: they depend on the lane and the step length only).
#[inline]
pub fn step_with<L: LapStrategy>(
    car: &Car,
    track: &Track,
    k: &Kernel,
    consts: &LaneConsts<f64>,
    strategy: &L,
    st: &mut LaneState,
) -> StepReport {
    if st.status != LapStatus::Running {
        return StepReport::default();
    }
    let mut state = State::<f64>::splat(st);
    let c = advance::<f64, &L>(car, track, k, consts, &strategy, &mut state);
    *st = state.lane(0);
    let [elevation_m, sin_grade, cos_grade, speed_limit_mps] = c.road;
    let mut r = StepReport {
        target_mps: c.target_mps,
        demand_a: c.demand_a,
        elec: c.elec.into(),
        motor_speed_rpm: c.motor_speed_rpm,
        motor_torque_nm: c.motor_torque_nm,
        tractive_n: c.tractive_n,
        road: TrackPoint {
            elevation_m,
            sin_grade,
            cos_grade,
            speed_limit_mps,
        },
        ..StepReport::default()
    };
    if c.cutoff {
        // The lap ended before the forces: the report stops at the electrical point.
        return r;
    }
    let (aero_n, rolling_n, grade_n) = c.load;
    r.load = RoadLoad {
        aero_n,
        rolling_n,
        grade_n,
    };
    r.brake_n = c.brake_n;
    r.accel_mps2 = c.accel_mps2;
    if st.status == LapStatus::NumericalFailure {
        return r;
    }
    r.h_s = c.h_s;
    r.dx_m = c.dx_m;
    r.gear = st.gear;
    r.breaker_heat = c.breaker_heat;
    r
}
