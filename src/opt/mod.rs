//! Optimisers: strategies as decision vectors, the race objective, the convex lower bound, the
//! baseline, the searches, and the tolerance and recovery studies.
//!
//! - [`bound`]: the convex lower bound on lap and race time (clarabel), with its seed speed
//!   profile.
//! - [`strategy`]: a race strategy and the bounded decision vector the searches move.
//! - [`objective`]: the race as a cost over a population, evaluated in the batch simulator.
//! - [`baseline`]: the paper's thresholds with a constant target tuned to the rules.
//! - [`dp`]: dynamic-programming optimal control of one attack, and its strategy.
//! - [`cmaes`]: a separable CMA-ES as an argmin solver.
//! - [`pipeline`]: one space optimised start to end: baseline, bound seeds, search, re-check.
//! - [`evaluator`]: the seam where a search hands a population to be raced (in process, or
//!   elsewhere).
//! - [`search`]: threshold grid, particle swarm, CMA-ES and Nelder–Mead, with checkpoints.
//! - [`robust`]: the robust search from the deterministic optimum, both plans out of sample.
//! - [`sample`]: random strategy batches for benchmarks and tests.

pub mod assess;
pub mod baseline;
pub mod bound;
pub mod calibrate;
pub mod cmaes;
pub mod dp;
pub mod evaluator;
pub mod objective;
pub mod pipeline;
pub mod recovery;
pub mod robust;
pub mod sample;
pub mod search;
pub mod sensitivity;
pub mod strategy;
pub mod tolerance;
