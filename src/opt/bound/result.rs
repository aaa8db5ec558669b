//! What a solve of the bound gives: its status and, when it solved, the numbers.

use crate::model::profile::Profile;
use crate::model::table::TableError;

/// How the solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundStatus {
    /// Solved to full accuracy.
    Solved,
    /// Solved to reduced accuracy.
    AlmostSolved,
    /// No strategy can finish: e.g. a climb the car cannot take, or a budget too small.
    Infeasible,
    /// The program is unbounded (a modelling error; it cannot happen with a positive time).
    Unbounded,
    /// Iteration limit reached.
    MaxIterations,
    /// Time limit reached.
    MaxTime,
    /// The solver stopped making progress.
    InsufficientProgress,
    /// The solver failed numerically.
    NumericalError,
}

impl BoundStatus {
    /// Short name as written in results.
    pub fn as_str(&self) -> &'static str {
        match self {
            BoundStatus::Solved => "solved",
            BoundStatus::AlmostSolved => "almost_solved",
            BoundStatus::Infeasible => "infeasible",
            BoundStatus::Unbounded => "unbounded",
            BoundStatus::MaxIterations => "max_iterations",
            BoundStatus::MaxTime => "max_time",
            BoundStatus::InsufficientProgress => "insufficient_progress",
            BoundStatus::NumericalError => "numerical_error",
        }
    }
}

impl std::fmt::Display for BoundStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One attack of a solved bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AttackBound {
    /// Lower bound on the attack's time, s.
    pub time_s: f64,
    /// Battery terminal energy of the bound's solution (the least its work and losses need), J.
    pub energy_j: f64,
    /// The least charge that delivers that energy at the segments' times, C.
    pub charge_c: f64,
    /// Speed at the grid nodes, m/s (`√b`).
    pub node_speed_mps: Vec<f64>,
    /// Speed over each segment, m/s (`c = √w`, the rms of the speed over the segment).
    pub segment_speed_mps: Vec<f64>,
}

/// The numbers of a solved bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoundSolution {
    /// Lower bound on the sum of the attack times, s.
    pub total_time_s: f64,
    /// Per attack.
    pub attacks: Vec<AttackBound>,
    /// Terminal energy over all attacks, J.
    pub energy_j: f64,
    /// Charge over all attacks, C.
    pub charge_c: f64,
    /// True when the energy budget limits the bound (its dual elasticity exceeds
    /// [`super::BIND_ELASTICITY`]).
    pub energy_budget_binds: bool,
    /// True when the charge budget limits the bound.
    pub charge_budget_binds: bool,
    /// Time the bound would gain per extra joule of energy budget (dual), s/J.
    pub time_per_energy_s_per_j: f64,
    /// Time the bound would gain per extra coulomb of charge budget (dual), s/C.
    pub time_per_charge_s_per_c: f64,
    /// The least cumulative charge the solution needs by each SOC checkpoint (the end of each
    /// chunk of [`super::BoundSettings::soc_checkpoint_m`], in time order over the attacks), C: each
    /// segment's energy and time at the battery the program credits it with.
    pub checkpoint_charge_c: Vec<f64>,
    /// Grid nodes, m.
    pub nodes_m: Vec<f64>,
    /// Segment midpoints, m.
    pub segment_mid_m: Vec<f64>,
}

impl BoundSolution {
    /// The seed target-speed profile of attack `attack` (0-based): the segment speeds at the
    /// segment midpoints, piecewise linear and clamped at the ends.
    pub fn seed_profile(&self, attack: usize) -> Result<Profile, TableError> {
        Profile::from_knots(
            self.segment_mid_m.clone(),
            self.attacks[attack].segment_speed_mps.clone(),
        )
    }
}

/// The outcome of a solve: a status, and the numbers when it solved.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoundResult {
    /// How the solve ended.
    pub status: BoundStatus,
    /// The bound, when the status is solved or almost solved.
    pub solution: Option<BoundSolution>,
    /// Energy budget of this solve, J.
    pub energy_budget_j: f64,
    /// Charge budget, C.
    pub charge_budget_c: f64,
    /// First position the speed ceiling says no car gets past, m (the bound is then infeasible).
    pub stuck_at_m: Option<f64>,
    /// Time to build the problem and set up the solver, s.
    pub setup_time_s: f64,
    /// Time of the solve itself, s.
    pub solve_time_s: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Variables of the program.
    pub variables: usize,
    /// Constraint rows of the program.
    pub constraints: usize,
}

impl BoundResult {
    /// The bound on the time, s, when the solve solved (the solution is there only then).
    pub fn time_s(&self) -> Option<f64> {
        self.solution.as_ref().map(|s| s.total_time_s)
    }
}
