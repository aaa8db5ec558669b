//! The SIMD batch kernel: W lanes step together through [`advance`], the step's one definition,
//! at `R = Lanes<W>`; a lane that ends its lap is stored back and its slot refilled from the
//! chunk's queue, so that a chunk never waits for its slowest lane with empty slots.
//!
//! **Dispatch.** `pulp` detects the instruction set at run time and runs the chunk inside a
//! `#[target_feature]` region: AVX-512 (`x86-v4`) with 8 lanes a register, two registers side by
//! side (`F64x8x2`: 16 slots, so that one register's long division and square-root chain runs
//! while the other's waits), AVX2 + FMA (`x86-v3`) with 4, and otherwise the scalar path (each
//! lane run to its end by the scalar step). The kernel is inlined into that region, so each
//! lane-wise operation compiles to one vector instruction (two for the pair).
//! FMA is enabled but never used: Rust does not contract `a * b + c`, so every lane computes the
//! scalar step's bits.

use super::{StateChunk, StrategyBatch};
use crate::model::Car;
use crate::model::plant::PlantLane;
#[cfg(target_arch = "x86_64")]
use crate::model::real::{Mask, Real};
#[cfg(target_arch = "x86_64")]
use crate::model::real_x86::{F64x4, F64x8, F64x8x2};
use crate::model::track::Track;
use crate::sim::step::{Kernel, Lane, LapStatus};
#[cfg(target_arch = "x86_64")]
use crate::sim::step::{LaneConsts, State, advance};

use super::ParamBatch;

/// An instruction set the batch kernel runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Isa {
    /// One lane at a time, the scalar step (any CPU).
    Scalar,
    /// x86-64 AVX2 + FMA (x86-64-v3): 4 lanes.
    Avx2,
    /// x86-64 AVX-512 F/BW/CD/DQ/VL (x86-64-v4): 8 lanes.
    Avx512,
}

impl Isa {
    /// The best instruction set this CPU has.
    pub fn best() -> Isa {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find(|i| i.available())
            .unwrap_or(Isa::Scalar)
    }

    /// True if this CPU runs it.
    pub fn available(self) -> bool {
        match self {
            Isa::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => pulp::x86::V3::try_new().is_some(),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => pulp::x86::V4::try_new().is_some(),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Every instruction set this CPU runs, scalar first.
    pub fn all_available() -> Vec<Isa> {
        [Isa::Scalar, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| i.available())
            .collect()
    }

    /// f64 lanes per instruction.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Scalar => 1,
            Isa::Avx2 => 4,
            Isa::Avx512 => 8,
        }
    }

    /// Name as written in results.
    pub fn as_str(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

/// What a chunk needs, shared by every lane.
#[derive(Clone, Copy)]
pub(super) struct Shared<'a> {
    pub car: &'a Car,
    pub track: &'a Track,
    pub kernel: &'a Kernel,
    pub strategies: &'a StrategyBatch,
    pub params: &'a ParamBatch,
}

impl Shared<'_> {
    /// The constants of batch lane `i`.
    #[inline]
    pub fn lane(&self, i: usize) -> Lane {
        let mut lane = Lane::new(self.car, &self.params.get(i));
        lane.plant = self
            .params
            .plant
            .get(i)
            .map(|p| PlantLane::new(p, self.kernel.dt_s));
        lane
    }
}

/// Runs every lane of the chunk `ch` (batch lanes `base..base + ch.len()`) to the end of its lap
/// on `isa` (which must be available); returns the steps simulated.
pub(super) fn run_chunk(isa: Isa, sh: Shared, ch: &mut StateChunk, base: usize) -> u64 {
    // A chunk of a few lanes fills too little of a register to gain from it.
    let running = ch
        .status
        .iter()
        .filter(|&&s| s == LapStatus::Running)
        .count();
    let isa = if 4 * running <= isa.lanes() {
        Isa::Scalar
    } else {
        isa
    };
    match isa {
        Isa::Scalar => super::run_chunk_scalar(sh, ch, base),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            let simd = pulp::x86::V3::try_new().expect("AVX2 is available");
            pulp::Simd::vectorize(
                simd,
                Chunk::<F64x4> {
                    sh,
                    ch,
                    base,
                    lanes: std::marker::PhantomData,
                },
            )
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            let simd = pulp::x86::V4::try_new().expect("AVX-512 is available");
            // The register pair pays only when both registers have lanes: a small batch's chunk
            // (a swarm generation cut for two threads) of eight lanes or fewer runs one register.
            if running <= 8 {
                pulp::Simd::vectorize(
                    simd,
                    Chunk::<F64x8> {
                        sh,
                        ch,
                        base,
                        lanes: std::marker::PhantomData,
                    },
                )
            } else {
                pulp::Simd::vectorize(
                    simd,
                    Chunk::<F64x8x2> {
                        sh,
                        ch,
                        base,
                        lanes: std::marker::PhantomData,
                    },
                )
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => super::run_chunk_scalar(sh, ch, base),
    }
}

#[cfg(target_arch = "x86_64")]
struct Chunk<'s, 'c, 'd, R> {
    sh: Shared<'s>,
    ch: &'c mut StateChunk<'d>,
    base: usize,
    lanes: std::marker::PhantomData<R>,
}

#[cfg(target_arch = "x86_64")]
impl<R: Real> pulp::WithSimd for Chunk<'_, '_, '_, R> {
    type Output = u64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> u64 {
        run_lanes::<R>(self.sh, self.ch, self.base)
    }
}

#[cfg(target_arch = "x86_64")]
const EMPTY: usize = usize::MAX;

/// The refilling loop over the lanes of `R`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn run_lanes<R: Real>(sh: Shared, ch: &mut StateChunk, base: usize) -> u64 {
    let n = ch.len();
    // The queue: the chunk's running lanes in order (the others are left as they are).
    let mut cursor = 0;
    let mut pop = |ch: &StateChunk| {
        while cursor < n {
            cursor += 1;
            if ch.status[cursor - 1] == LapStatus::Running {
                return Some(cursor - 1);
            }
        }
        None
    };
    let Some(first) = pop(ch) else {
        return 0;
    };
    // Every slot starts as a copy of the first lane; a slot without a lane is not running.
    let mut idle = ch.load(first);
    idle.status = LapStatus::Finished;
    let first_lane = sh.lane(base + first);
    let mut state = State::<R>::splat(&idle);
    let mut consts = LaneConsts::<R>::splat(sh.car, sh.kernel, &first_lane);
    let mut strategy = R::splat_of(sh.strategies.lane(base + first));
    let mut slot: R::Of<usize> = R::splat_of(EMPTY);
    let mut next = Some(first);
    let mut busy = 0usize;
    let mut steps = 0u64;
    let mut queued = true;
    loop {
        for j in 0..R::LANES {
            if !queued || busy == R::LANES {
                break;
            }
            if R::of(&slot, j) != EMPTY {
                continue;
            }
            let Some(lane) = next.take().or_else(|| pop(ch)) else {
                queued = false;
                break;
            };
            load_slot(
                sh,
                ch,
                base,
                lane,
                j,
                &mut state,
                &mut consts,
                &mut strategy,
            );
            *R::of_mut(&mut slot, j) = lane;
            busy += 1;
        }
        if busy == 0 {
            break;
        }
        advance(sh.car, sh.track, sh.kernel, &consts, &strategy, &mut state);
        steps += busy as u64;
        // Only a step that ended a lap (or a register with empty slots) has slots to store.
        if busy == R::LANES && !(!state.running).any() {
            continue;
        }
        for j in 0..R::LANES {
            let lane = R::of(&slot, j);
            if lane != EMPTY && R::of(&state.status, j) != LapStatus::Running {
                ch.store(lane, &state.lane(j));
                *R::of_mut(&mut slot, j) = EMPTY;
                busy -= 1;
            }
        }
        // The queue is empty and only a few slots are busy: a step of the whole register would
        // cost more than the scalar steps of those lanes, so they finish on the scalar path
        // (the same bits).
        if busy > 0 && 4 * busy <= R::LANES && next.is_none() {
            // Peek: a lane taken from the queue waits in `next` for the next refill.
            next = pop(ch);
        }
        if busy > 0 && 4 * busy <= R::LANES && next.is_none() {
            for j in (0..R::LANES).filter(|&j| R::of(&slot, j) != EMPTY) {
                let lane = R::of(&slot, j);
                let mut st = state.lane(j);
                let strategy = sh.strategies.lane(base + lane);
                let k = sh.kernel;
                steps += super::run_to_end(
                    sh.car,
                    sh.track,
                    k,
                    &sh.lane(base + lane),
                    &strategy,
                    &mut st,
                );
                ch.store(lane, &st);
            }
            break;
        }
    }
    steps
}

#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn load_slot<'a, R: Real>(
    sh: Shared<'a>,
    ch: &StateChunk,
    base: usize,
    lane: usize,
    j: usize,
    state: &mut State<R>,
    consts: &mut LaneConsts<R>,
    strategy: &mut R::Of<super::LaneStrategy<'a>>,
) {
    state.set_lane(j, &ch.load(lane));
    consts.set_lane(j, sh.car, sh.kernel, &sh.lane(base + lane));
    *R::of_mut(strategy, j) = sh.strategies.lane(base + lane);
}
