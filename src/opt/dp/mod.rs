//! Dynamic-programming optimal control of one attack (docs/dp.md).
//!
//! The lap is cut into distance stages of at most `stage_m` (1–5 m). The state at a stage's
//! start is the speed, on a grid of step `speed_step_mps`; the controls are coasting, or a motor
//! current demand of `k / levels` of the controller's largest (its motor-current rating) in any
//! gear (free shifts: any gear at any time, no shift pause). A transition holds the forces of its
//! start over the stage, as the step kernel holds them over a step: the controller's limits and
//! duty limit, its low-voltage cutback, the battery-current cap, the motor map and the gear's
//! force factor, all from the model's own functions ([`solve`]). The battery is taken at the
//! stage's SOC along the previous solution, iterated until the lap time settles. Above the
//! cornering envelope the only control is the simulator's: no drive and the automatic brake.
//!
//! - [`grid`]: the stages and the speed grid with its interpolation.
//! - `drive`: a transition's drive, kept across the stages that share the pack state and cap.
//! - [`solve`]: the transition, the backward pass (rayon across the speed grid) and the forward
//!   pass that reads the solution off.
//! - [`rules`]: the same with the scenario's shift rules (the gear and the time since the last
//!   shift in the state; a shift pauses the drive; gear jumps where allowed).
//! - [`race`]: the race's attacks under the race rules, each DP priced on charge and heat, the
//!   prices searched by racing the exported strategies.
//! - [`seed`]: the rules DP's strategy as seeds of the search.
//! - [`export`]: the solution as a strategy the race simulator drives (the upper bound).

pub mod bound;
mod drive;
pub mod export;
pub mod grid;
pub mod race;
pub mod rules;
pub mod seed;
pub mod solve;

pub use rules::{DpShift, RulesSolution, ShiftRules, solve_lap_with_rules};
pub use solve::{DpSolution, DpStage, solve_lap};

/// What the dynamic programme solves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpSettings {
    /// Largest stage length, m.
    pub stage_m: f64,
    /// Speed grid step, m/s.
    pub speed_step_mps: f64,
    /// Current levels above coasting (the demand is `k / levels` of the motor-current rating).
    pub levels: usize,
    /// Battery-current cap, A (the controller's limit unless set).
    pub cap_a: f64,
    /// Speed at the start, m/s (0: standing).
    pub start_speed_mps: f64,
    /// SOC at the start, 0–1.
    pub soc_start: f64,
    /// Top of the speed grid, m/s, where the track has no cornering envelope.
    pub max_speed_mps: f64,
    /// Largest number of SOC iterations (backward and forward passes).
    pub max_iterations: usize,
    /// The simulator's step, s, with which the automatic brake is integrated.
    pub dt_s: f64,
    /// Prices on the charge drawn and the breaker's heat added to each stage's time (zero: the
    /// fastest attack; the race DP, [`race`], sets them).
    pub prices: Prices,
    /// The breaker's state at the start (cold: zero; the race DP carries it over).
    pub breaker_start: crate::model::breaker::BreakerState,
}

/// Lagrange prices added to a stage's cost: `Δt + λ_q · I Δt + λ_h · (I / I_rated)² Δt`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Prices {
    /// λ_q: seconds per coulomb drawn from the battery.
    pub charge_s_per_c: f64,
    /// λ_h: seconds per unit of `∫ (I / I_rated)² dt` (s), the quantity that heats the breaker's
    /// two nodes (`model::breaker`), `I_rated` the breaker's rating.
    pub heat_s_per_k2s: f64,
}

impl DpSettings {
    /// Defaults for a car: 2 m stages, 0.1 m/s speed step, 20 current levels, the controller's
    /// battery-current limit, a standing start at `soc_start`, the simulator's step `dt_s`.
    pub fn new(car: &crate::model::Car, soc_start: f64, dt_s: f64) -> Self {
        Self {
            stage_m: 2.0,
            speed_step_mps: 0.1,
            levels: 20,
            cap_a: car.controller.battery_current_limit_a,
            start_speed_mps: 0.0,
            soc_start,
            max_speed_mps: 30.0,
            max_iterations: 6,
            dt_s,
            prices: Prices::default(),
            breaker_start: Default::default(),
        }
    }
}

/// Why the programme could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DpError {
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
    /// No control sequence finishes the lap from the start.
    #[error(
        "no control finishes the lap from the start (the car cannot climb or the pack is empty)"
    )]
    Infeasible,
}
