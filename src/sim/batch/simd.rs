//! The SIMD batch kernel: W lanes step together through [`advance`], the step's one definition,
//! at `R = Lanes<W>`; a lane that ends its lap is stored back and its slot refilled from the
//! chunk's queue, so that a chunk never waits for its slowest lane with empty slots.
//!
//! **Dispatch.** `pulp` detects the instruction set at run time and runs the chunk inside a
//! `#[target_feature]` region: AVX-512 (`x86-v4`) with 8 lanes, AVX2 + FMA (`x86-v3`) with 4, and
//! otherwise the scalar path (each lane run to its end by the scalar step). The kernel is
//! inlined into that region, so each lane-wise operation compiles to one vector instruction.
//! FMA is enabled but never used: Rust does not contract `a * b + c`, so every lane computes the
//! scalar step's bits.

use super::{StateChunk, StrategyBatch};
use crate::model::Car;
use crate::model::plant::PlantLane;
use crate::model::real::{Lanes, Real};
use crate::model::track::Track;
use crate::sim::step::{Kernel, Lane, LaneConsts, LapStatus, State, advance};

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
    match isa {
        Isa::Scalar => super::run_chunk_scalar(sh, ch, base),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            let simd = pulp::x86::V3::try_new().expect("AVX2 is available");
            pulp::Simd::vectorize(simd, Chunk::<4> { sh, ch, base })
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            let simd = pulp::x86::V4::try_new().expect("AVX-512 is available");
            pulp::Simd::vectorize(simd, Chunk::<8> { sh, ch, base })
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => super::run_chunk_scalar(sh, ch, base),
    }
}

struct Chunk<'s, 'c, 'd, const W: usize> {
    sh: Shared<'s>,
    ch: &'c mut StateChunk<'d>,
    base: usize,
}

impl<const W: usize> pulp::WithSimd for Chunk<'_, '_, '_, W> {
    type Output = u64;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> u64 {
        run_lanes::<W>(self.sh, self.ch, self.base)
    }
}

const EMPTY: usize = usize::MAX;

/// The refilling loop over W slots.
#[inline(always)]
fn run_lanes<const W: usize>(sh: Shared, ch: &mut StateChunk, base: usize) -> u64 {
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
    let mut state = State::<Lanes<W>>::splat(&idle);
    let mut consts = LaneConsts::<Lanes<W>>::splat(sh.car, sh.kernel, &first_lane);
    let mut strategy = [sh.strategies.lane(base + first); W];
    let mut slot = [EMPTY; W];
    let mut next = Some(first);
    let mut busy = 0usize;
    for j in 0..W {
        let Some(lane) = next.take().or_else(|| pop(ch)) else {
            break;
        };
        load_slot(sh, ch, base, lane, j, &mut state, &mut consts, &mut strategy);
        slot[j] = lane;
        busy += 1;
    }
    let mut steps = 0u64;
    while busy > 0 {
        advance(sh.car, sh.track, sh.kernel, &consts, &strategy, &mut state);
        steps += busy as u64;
        for j in 0..W {
            if slot[j] == EMPTY || state.status[j] == LapStatus::Running {
                continue;
            }
            ch.store(slot[j], &state.lane(j));
            slot[j] = EMPTY;
            busy -= 1;
            if let Some(lane) = pop(ch) {
                load_slot(sh, ch, base, lane, j, &mut state, &mut consts, &mut strategy);
                slot[j] = lane;
                busy += 1;
            }
        }
    }
    steps
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn load_slot<'a, const W: usize>(
    sh: Shared<'a>,
    ch: &StateChunk,
    base: usize,
    lane: usize,
    j: usize,
    state: &mut State<Lanes<W>>,
    consts: &mut LaneConsts<Lanes<W>>,
    strategy: &mut [super::LaneStrategy<'a>; W],
) {
    state.set_lane(j, &ch.load(lane));
    consts.set_lane(j, sh.car, sh.kernel, &sh.lane(base + lane));
    strategy[j] = sh.strategies.lane(base + lane);
    debug_assert!(<Lanes<W> as Real>::LANES == W);
}
