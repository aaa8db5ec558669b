//! Simulation: the one step kernel, the scalar lap with its full trace, the batch of many
//! candidate laps, the race, and the race strategy the simulators drive.

pub mod batch;
pub mod lap;
pub mod monte_carlo;
pub mod plan;
pub mod race;
pub mod resume;
pub mod step;

pub use lap::{EnergyBreakdown, LapRun, LapSummary, Trace, lap_summary, run_lap};
pub use plan::{AttackPlan, KnotProfile, RaceStrategy};
pub use step::{
    Kernel, Lane, LaneState, LapStart, LapStatus, LapStrategy, SimSettings, StepReport, Strategy,
    Totals, step, step_with,
};
