//! The batch simulator: many candidate laps at once, summaries only.
//!
//! **Storage** is a struct of arrays: the lanes' state ([`StateBatch`]: one `Vec` per field),
//! their physical parameters ([`ParamBatch`]) and their strategies ([`StrategyBatch`]: knot
//! positions shared by the population, one row of values per lane). A million lanes of a typical
//! population take a few hundred bytes each ([`bytes_per_lane`]).
//!
//! **Work** is split into chunks of [`RUN_CHUNK_LANES`] lanes, spread over threads with rayon's
//! work stealing. Inside a chunk the SIMD kernel ([`Isa`]: AVX-512 with 8 lanes, AVX2 with 4,
//! chosen at run time) steps W lanes together through the step's one definition
//! ([`crate::sim::step::advance`] over a SIMD number type); a lane that ends its lap is stored
//! back and its slot refilled from the chunk's queue, so a batch whose laps end at very different
//! times keeps its rate. Without SIMD each lane is loaded into a [`LaneState`], run to the end of
//! its lap by the scalar [`step`](crate::sim::step::step) and stored back. Every instruction set
//! gives the same bits.

mod simd;
mod strategy;

pub use simd::Isa;
pub use strategy::{Knots, LaneStrategy, LaneValues, StrategyBatch};

use rayon::prelude::*;

use crate::model::Car;
use crate::model::breaker::BreakerState;
use crate::model::driver::PidState;
use crate::model::plant::Plant;
use crate::model::table::TableError;
use crate::model::track::Track;
use crate::model::vehicle::VehicleParams;
use crate::sim::lap::LapSummary;
use crate::sim::step::{
    Hints, Kernel, Lane, LaneConsts, LaneState, LapStart, LapStatus, LapStrategy, State, Totals,
    advance,
};

/// Lanes per unit of parallel work when the lanes' states are set up.
pub const CHUNK_LANES: usize = 8;

/// Most lanes per unit of parallel work of a run: enough for the SIMD slots to be refilled many
/// times (a chunk does not wait for its slowest lane with empty slots). A small batch (a swarm's
/// generation) is cut finer, into about four chunks per thread, so that every thread has work.
pub const RUN_CHUNK_LANES: usize = 128;

/// Why a batch could not be assembled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BatchError {
    /// A knot axis is not valid.
    #[error("{what}: {source}")]
    Knots {
        /// Which profile.
        what: &'static str,
        /// The table error.
        source: TableError,
    },
    /// A lane's row has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Row {
        /// Which row.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

/// The physical parameters of every lane (struct of arrays).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParamBatch {
    /// Mass with driver, kg.
    pub mass_kg: Vec<f64>,
    /// Rolling-resistance coefficient.
    pub rolling_resistance: Vec<f64>,
    /// Drag area, m².
    pub drag_area_m2: Vec<f64>,
    /// Cell capacity, A·h.
    pub cell_capacity_ah: Vec<f64>,
    /// Each lane's sampled car where it differs from the nominal one (empty: every lane is the
    /// nominal car; otherwise one per lane).
    pub plant: Vec<Plant>,
}

impl ParamBatch {
    /// `lanes` copies of `p`.
    pub fn uniform(p: &VehicleParams, lanes: usize) -> Self {
        Self {
            mass_kg: vec![p.mass_kg; lanes],
            rolling_resistance: vec![p.rolling_resistance; lanes],
            drag_area_m2: vec![p.drag_area_m2; lanes],
            cell_capacity_ah: vec![p.cell_capacity_ah; lanes],
            plant: Vec::new(),
        }
    }

    /// Adds a lane.
    pub fn push(&mut self, p: &VehicleParams) {
        self.mass_kg.push(p.mass_kg);
        self.rolling_resistance.push(p.rolling_resistance);
        self.drag_area_m2.push(p.drag_area_m2);
        self.cell_capacity_ah.push(p.cell_capacity_ah);
    }

    /// Lane `i`'s parameters.
    #[inline]
    pub fn get(&self, i: usize) -> VehicleParams {
        VehicleParams {
            mass_kg: self.mass_kg[i],
            rolling_resistance: self.rolling_resistance[i],
            drag_area_m2: self.drag_area_m2[i],
            cell_capacity_ah: self.cell_capacity_ah[i],
        }
    }

    /// Number of lanes.
    pub fn len(&self) -> usize {
        self.mass_kg.len()
    }

    /// True without lanes.
    pub fn is_empty(&self) -> bool {
        self.mass_kg.is_empty()
    }
}

/// Declares the state batch (one `Vec` per field) and its mutable chunk view.
macro_rules! soa {
    ($(#[$m:meta])* struct $name:ident, $chunk:ident { $($(#[$fm:meta])* $field:ident: $ty:ty,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, PartialEq, Default)]
        pub struct $name {
            $($(#[$fm])* pub $field: Vec<$ty>,)*
        }

        /// A mutable window of lanes of the state batch.
        #[derive(Debug)]
        pub struct $chunk<'a> {
            $($(#[$fm])* pub $field: &'a mut [$ty],)*
        }

        impl $name {
            /// Number of lanes.
            pub fn len(&self) -> usize {
                let mut n = usize::MAX;
                $(n = n.min(self.$field.len());)*
                n
            }

            /// True without lanes.
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }

            /// Bytes of state per lane.
            pub const BYTES_PER_LANE: usize = 0 $(+ std::mem::size_of::<$ty>())*;

            fn resize(&mut self, lanes: usize) {
                $(self.$field.resize(lanes, Default::default());)*
            }

            /// Splits the lanes into windows of `size`.
            pub fn chunks_mut(&mut self, size: usize) -> Vec<$chunk<'_>> {
                let mut left = self.len();
                $(let mut $field: &mut [$ty] = &mut self.$field[..left];)*
                let mut out = Vec::with_capacity(left.div_ceil(size.max(1)));
                while left > 0 {
                    let n = size.min(left);
                    left -= n;
                    out.push($chunk {
                        $($field: {
                            let (head, tail) = std::mem::take(&mut $field).split_at_mut(n);
                            $field = tail;
                            head
                        },)*
                    });
                }
                out
            }
        }
    };
}

soa! {
    /// The state of every lane (struct of arrays): the fields of [`LaneState`], flattened.
    struct StateBatch, StateChunk {
        /// s.
        time_s: f64,
        /// m.
        distance_m: f64,
        /// m/s.
        speed_mps: f64,
        /// 0-based.
        gear: u8,
        /// 0–1.
        soc: f64,
        /// SOC at the start of the lap.
        soc_start: f64,
        /// Breaker fast node.
        breaker_fast: f64,
        /// Breaker slow node.
        breaker_slow: f64,
        /// Controller's breaker estimate, fast node.
        estimate_fast: f64,
        /// Controller's breaker estimate, slow node.
        estimate_slow: f64,
        /// Lagged current demand, A.
        lagged_demand_a: f64,
        /// Breaker open.
        breaker_open: bool,
        /// PID integral, m.
        pid_integral_m: f64,
        /// PID previous speed, m/s.
        pid_prev_speed_mps: f64,
        /// Controller held the demand back.
        held_back: bool,
        /// s.
        last_shift_s: f64,
        /// s.
        shift_until_s: f64,
        /// s.
        still_s: f64,
        /// Lap status.
        status: LapStatus,
        /// J.
        battery_energy_j: f64,
        /// C.
        charge_c: f64,
        /// A.
        max_battery_current_a: f64,
        /// Fraction of trip.
        max_breaker_heat: f64,
        /// V.
        min_battery_voltage_v: f64,
        /// Count.
        shifts: u32,
        /// Count.
        breaker_trips: u32,
    }
}

impl StateChunk<'_> {
    /// Number of lanes in the window.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True without lanes.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Lane `j` of the window as a [`LaneState`].
    #[inline]
    pub fn load(&self, j: usize) -> LaneState {
        LaneState {
            time_s: self.time_s[j],
            distance_m: self.distance_m[j],
            speed_mps: self.speed_mps[j],
            gear: self.gear[j] as usize,
            soc: self.soc[j],
            breaker: BreakerState {
                fast: self.breaker_fast[j],
                slow: self.breaker_slow[j],
            },
            estimate: BreakerState {
                fast: self.estimate_fast[j],
                slow: self.estimate_slow[j],
            },
            lagged_demand_a: self.lagged_demand_a[j],
            breaker_open: self.breaker_open[j],
            pid: PidState {
                integral_m: self.pid_integral_m[j],
                prev_speed_mps: self.pid_prev_speed_mps[j],
            },
            held_back: self.held_back[j],
            last_shift_s: self.last_shift_s[j],
            shift_until_s: self.shift_until_s[j],
            still_s: self.still_s[j],
            status: self.status[j],
            // Hints are not stored: they never change a result (see `Hints`).
            hints: Hints::default(),
            totals: Totals {
                battery_energy_j: self.battery_energy_j[j],
                charge_c: self.charge_c[j],
                max_battery_current_a: self.max_battery_current_a[j],
                max_breaker_heat: self.max_breaker_heat[j],
                min_battery_voltage_v: self.min_battery_voltage_v[j],
                shifts: self.shifts[j],
                breaker_trips: self.breaker_trips[j],
            },
        }
    }

    /// Stores `st` as lane `j` of the window.
    #[inline]
    pub fn store(&mut self, j: usize, st: &LaneState) {
        self.time_s[j] = st.time_s;
        self.distance_m[j] = st.distance_m;
        self.speed_mps[j] = st.speed_mps;
        self.gear[j] = st.gear as u8;
        self.soc[j] = st.soc;
        self.breaker_fast[j] = st.breaker.fast;
        self.breaker_slow[j] = st.breaker.slow;
        self.estimate_fast[j] = st.estimate.fast;
        self.estimate_slow[j] = st.estimate.slow;
        self.lagged_demand_a[j] = st.lagged_demand_a;
        self.breaker_open[j] = st.breaker_open;
        self.pid_integral_m[j] = st.pid.integral_m;
        self.pid_prev_speed_mps[j] = st.pid.prev_speed_mps;
        self.held_back[j] = st.held_back;
        self.last_shift_s[j] = st.last_shift_s;
        self.shift_until_s[j] = st.shift_until_s;
        self.still_s[j] = st.still_s;
        self.status[j] = st.status;
        let t = &st.totals;
        self.battery_energy_j[j] = t.battery_energy_j;
        self.charge_c[j] = t.charge_c;
        self.max_battery_current_a[j] = t.max_battery_current_a;
        self.max_breaker_heat[j] = t.max_breaker_heat;
        self.min_battery_voltage_v[j] = t.min_battery_voltage_v;
        self.shifts[j] = t.shifts;
        self.breaker_trips[j] = t.breaker_trips;
    }
}

impl StateBatch {
    /// Lanes at the start of a lap: lane `i` starts from `starts(i)` with strategy `i`.
    pub fn start(
        car: &Car,
        strategies: &StrategyBatch,
        starts: impl Fn(usize) -> LapStart + Sync,
    ) -> Self {
        let n = strategies.len();
        let mut b = StateBatch::default();
        b.resize(n);
        b.chunks_mut(CHUNK_LANES)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, mut ch)| {
                for j in 0..ch.len() {
                    let i = c * CHUNK_LANES + j;
                    let start = starts(i);
                    ch.store(j, &LaneState::start(car, &strategies.lane(i), &start));
                    ch.soc_start[j] = start.soc;
                }
            });
        b
    }

    /// The breaker state of lane `i`.
    pub fn breaker(&self, i: usize) -> BreakerState {
        BreakerState {
            fast: self.breaker_fast[i],
            slow: self.breaker_slow[i],
        }
    }

    /// The summary of lane `i`.
    pub fn summary(&self, i: usize) -> LapSummary {
        LapSummary {
            status: self.status[i],
            lap_time_s: self.time_s[i],
            distance_m: self.distance_m[i],
            energy_wh: self.battery_energy_j[i] / 3600.0,
            charge_ah: self.charge_c[i] / 3600.0,
            soc_start: self.soc_start[i],
            soc_end: self.soc[i],
            max_battery_current_a: self.max_battery_current_a[i],
            max_breaker_heat: self.max_breaker_heat[i],
            min_battery_voltage_v: self.min_battery_voltage_v[i],
            shifts: self.shifts[i],
            breaker_trips: self.breaker_trips[i],
            end_speed_mps: self.speed_mps[i],
        }
    }

    /// All lanes' summaries.
    pub fn summaries(&self) -> Vec<LapSummary> {
        (0..self.len()).map(|i| self.summary(i)).collect()
    }
}

/// Runs a lane from its current state to the end of its lap.
#[inline]
pub fn run_to_end<L: LapStrategy>(
    car: &Car,
    track: &Track,
    k: &Kernel,
    lane: &Lane,
    strategy: &L,
    st: &mut LaneState,
) -> u64 {
    // The lane's constants once, and its state in the kernel's form for the whole lap.
    let consts = LaneConsts::<f64>::splat(car, k, lane);
    let mut state = State::<f64>::splat(st);
    let mut steps = 0;
    while state.status == LapStatus::Running {
        advance::<f64, &L>(car, track, k, &consts, &strategy, &mut state);
        steps += 1;
    }
    *st = state.lane(0);
    steps
}

/// Runs every lane of `state` to the end of its lap, in parallel on the current rayon pool, on
/// the best instruction set of this CPU ([`Isa::best`]). Returns the number of steps simulated.
pub fn run_batch(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    strategies: &StrategyBatch,
    params: &ParamBatch,
    state: &mut StateBatch,
) -> u64 {
    run_batch_on(Isa::best(), car, track, kernel, strategies, params, state)
}

/// [`run_batch`] on the instruction set `isa` (the scalar path where this CPU lacks it). Every
/// instruction set gives the same bits.
pub fn run_batch_on(
    isa: Isa,
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    strategies: &StrategyBatch,
    params: &ParamBatch,
    state: &mut StateBatch,
) -> u64 {
    assert_eq!(strategies.len(), state.len(), "one strategy per lane");
    assert_eq!(params.len(), state.len(), "one parameter set per lane");
    assert!(
        params.plant.is_empty() || params.plant.len() == state.len(),
        "no plant or one per lane"
    );
    let isa = if isa.available() { isa } else { Isa::Scalar };
    let sh = simd::Shared {
        car,
        track,
        kernel,
        strategies,
        params,
    };
    let w = isa.lanes();
    let per_thread = state.len() / (4 * rayon::current_num_threads());
    let size = per_thread.clamp(w, RUN_CHUNK_LANES.max(w)).div_ceil(w) * w;
    state
        .chunks_mut(size)
        .into_par_iter()
        .enumerate()
        .map(|(c, mut ch)| simd::run_chunk(isa, sh, &mut ch, c * size))
        .sum()
}

/// The scalar path of a chunk: each lane loaded, run to its end by the scalar step, stored.
fn run_chunk_scalar(sh: simd::Shared, ch: &mut StateChunk, base: usize) -> u64 {
    let mut steps = 0;
    for j in 0..ch.len() {
        let i = base + j;
        let lane = sh.lane(i);
        let strategy = sh.strategies.lane(i);
        let mut st = ch.load(j);
        steps += run_to_end(sh.car, sh.track, sh.kernel, &lane, &strategy, &mut st);
        ch.store(j, &st);
    }
    steps
}

/// Bytes per lane of a batch: state, parameters, strategy and summary.
pub fn bytes_per_lane(strategies: &StrategyBatch) -> usize {
    StateBatch::BYTES_PER_LANE
        + 4 * 8
        + std::mem::size_of::<Plant>()
        + strategies.bytes_per_lane()
        + std::mem::size_of::<LapSummary>()
}
