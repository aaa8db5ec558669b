//! Solving the program with clarabel and reading the result back in SI units.

use std::time::Instant;

use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
};

use super::problem::{OBJECTIVE_PER_TIME, Program, var};
use super::{AttackBound, BoundError, BoundProblem, BoundResult, BoundSolution, BoundStatus};

impl BoundStatus {
    fn of(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => BoundStatus::Solved,
            SolverStatus::AlmostSolved => BoundStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                BoundStatus::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                BoundStatus::Unbounded
            }
            SolverStatus::MaxIterations => BoundStatus::MaxIterations,
            SolverStatus::MaxTime => BoundStatus::MaxTime,
            SolverStatus::InsufficientProgress => BoundStatus::InsufficientProgress,
            SolverStatus::NumericalError
            | SolverStatus::Unsolved
            | SolverStatus::CallbackTerminated => BoundStatus::NumericalError,
        }
    }
}

/// Absolute and relative duality gap at which a solve counts as solved.
pub const SOLVER_GAP: f64 = 1e-6;

fn settings(p: &BoundProblem, refine: bool) -> Result<DefaultSettings<f64>, BoundError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        // Data updates (the budget sweep) need the problem as given.
        .presolve_enable(false)
        .max_iter(p.settings.max_iterations)
        .time_limit(time_limit_s(p))
        // A duality gap of 1e-6 (clarabel's default 1e-8) is far below every modelling margin
        // (a millisecond on a race), and the program often stalls below it: at 1e-7 kv40's race
        // under the rules on a 10 m grid ended "almost solved" after 51 iterations, at 1e-6 it
        // is solved after 44 at the same bound (1303.3 s).
        .tol_gap_abs(SOLVER_GAP)
        .tol_gap_rel(SOLVER_GAP)
        .iterative_refinement_enable(refine)
        .build()
        .map_err(|e| BoundError::Solver(e.to_string()))
}

/// A solve's time limit, s: the settings', or what is left until their deadline if that is less.
fn time_limit_s(p: &BoundProblem) -> f64 {
    let left_s = p.settings.solver_deadline.map_or(f64::INFINITY, |d| {
        d.saturating_duration_since(Instant::now())
            .as_secs_f64()
            .max(1e-3)
    });
    p.settings.solver_time_limit_s.min(left_s)
}

/// A solver set up for the problem.
pub(crate) fn solver(p: &BoundProblem) -> Result<DefaultSolver<f64>, BoundError> {
    solver_with_cost(p, &p.program.data.q)
}

/// A solver for the problem's constraints with the linear cost `q` instead of the time.
fn solver_with_cost(p: &BoundProblem, q: &[f64]) -> Result<DefaultSolver<f64>, BoundError> {
    let d = &p.program.data;
    let refine = p.settings.kkt_refinement;
    DefaultSolver::new(&d.p, q, &d.a, &d.b, &d.cones, settings(p, refine)?)
        .map_err(|e| BoundError::Solver(e.to_string()))
}

/// Solves with `solver`. Without [`BoundSettings::kkt_refinement`](super::BoundSettings) the
/// first solve does not refine the KKT system's solves: on kv40's race that is about a third less
/// work for about one more interior-point iteration, and it ends at the same tolerances (the
/// solver's residuals and gap are its iterates', refined or not). A solve that does not end
/// solved (or stopped by its time limit) runs again with refinement (clarabel's default), so that
/// every other outcome (almost solved, infeasible, stalled) is the refined solver's.
pub(crate) fn solve_refining(
    p: &BoundProblem,
    solver: &mut DefaultSolver<f64>,
) -> Result<(), BoundError> {
    solver.solve();
    // A solve stopped by its time limit would stop again: it gives no result either way.
    let done = matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::MaxTime
    );
    if !p.settings.kkt_refinement && !done {
        solver
            .update_settings(settings(p, true)?)
            .map_err(|e| BoundError::Solver(e.to_string()))?;
        solver.solve();
        // The next solve on this solver (a budget sweep) starts unrefined again.
        solver
            .update_settings(settings(p, false)?)
            .map_err(|e| BoundError::Solver(e.to_string()))?;
    }
    Ok(())
}

/// The least cumulative charge, C, any point of the program draws by checkpoint `c`
/// (`Ok(None)`: the program is infeasible, so it holds no race; `Err` on other failures).
pub(crate) fn least_checkpoint_charge(
    p: &BoundProblem,
    c: usize,
) -> Result<Option<f64>, BoundError> {
    if p.grid.stuck_at_m.is_some() {
        return Ok(None);
    }
    let l = &p.program.layout;
    let mut q = vec![0.0; p.program.data.q.len()];
    q[l.checkpoint(c).0] = 1.0;
    let mut s = solver_with_cost(p, &q)?;
    solve_refining(p, &mut s)?;
    match BoundStatus::of(s.solution.status) {
        // The lesser of the primal and the dual objective: the dual one is below the optimum
        // (weak duality) when the solve stops short of full accuracy.
        BoundStatus::Solved | BoundStatus::AlmostSolved => {
            let sol = &s.solution;
            Ok(Some(
                sol.obj_val.min(sol.obj_val_dual).max(0.0) * l.q_cp_ref,
            ))
        }
        BoundStatus::Infeasible => Ok(None),
        status => Err(BoundError::Unsolved {
            what: format!("least charge at checkpoint {c}"),
            status,
        }),
    }
}

/// Solves with `solver` (already holding the right data) and reads the result.
pub(crate) fn run(
    p: &BoundProblem,
    solver: &mut DefaultSolver<f64>,
    energy_budget_j: f64,
    setup_s: f64,
) -> Result<BoundResult, BoundError> {
    // A ceiling that falls to zero after the start leaves no race that finishes: infeasible
    // without a solve (the solver's own certificate is fragile on such programs).
    if p.grid.stuck_at_m.is_some() {
        return Ok(BoundResult {
            status: BoundStatus::Infeasible,
            solution: None,
            energy_budget_j,
            charge_budget_c: p.car.charge_available_c,
            stuck_at_m: p.grid.stuck_at_m,
            setup_time_s: setup_s,
            solve_time_s: 0.0,
            iterations: 0,
            variables: p.program.layout.len(),
            constraints: p.program.data.b.len(),
        });
    }
    let t0 = Instant::now();
    solve_refining(p, solver)?;
    let wall = t0.elapsed().as_secs_f64();
    let sol = &solver.solution;
    let status = BoundStatus::of(sol.status);
    let solution = matches!(status, BoundStatus::Solved | BoundStatus::AlmostSolved)
        .then(|| read(p, &p.program, &sol.x, &sol.z, energy_budget_j));
    Ok(BoundResult {
        status,
        solution,
        energy_budget_j,
        charge_budget_c: p.car.charge_available_c,
        stuck_at_m: p.grid.stuck_at_m,
        setup_time_s: setup_s,
        solve_time_s: wall,
        iterations: sol.iterations,
        variables: p.program.layout.len(),
        constraints: p.program.data.b.len(),
    })
}

fn read(p: &BoundProblem, pr: &Program, x: &[f64], z: &[f64], budget_j: f64) -> BoundSolution {
    let l = &pr.layout;
    let g = &p.grid;
    let rc = &p.car;
    let mut attacks = Vec::with_capacity(l.attacks);
    // The least charge each checkpoint's segments need at their own battery.
    let mut least_cp = vec![0.0f64; l.checkpoints];
    let chunks = l.checkpoints / l.attacks.max(1);
    for a in 0..l.attacks {
        let (mut time_s, mut energy_j, mut charge_c) = (0.0, 0.0, 0.0);
        for i in 0..l.n {
            let t = x[l.seg(a, i, var::T)] * l.t_ref;
            let e = (pr
                .energy_terms
                .iter()
                .map(|&(k, c)| c * x[l.seg(a, i, k)])
                .sum::<f64>()
                + pr.energy_t[i] * x[l.seg(a, i, var::T)])
                * l.e_ref;
            time_s += t;
            energy_j += e;
            let (v_hat, r) = pr.segment_battery[a * l.n + i];
            least_cp[a * chunks + i / pr.per_chunk] += least_charge_c(v_hat, r, e, t);
            charge_c += least_charge_c(rc.ocv_max_v, rc.resistance_min_ohm, e, t);
        }
        attacks.push(AttackBound {
            time_s,
            energy_j,
            charge_c,
            node_speed_mps: (0..=l.n)
                .map(|j| x[l.node(a, j)].max(0.0).sqrt() * l.v_ref)
                .collect(),
            segment_speed_mps: (0..l.n)
                .map(|i| x[l.seg(a, i, var::C)].max(0.0) * l.v_ref)
                .collect(),
        });
    }
    let total_time_s: f64 = attacks.iter().map(|a| a.time_s).sum();
    let checkpoint_charge_c = least_cp
        .iter()
        .scan(0.0, |sum, q| {
            *sum += q;
            Some(*sum)
        })
        .collect();
    // ∂(cost)/∂b_row = −z_row with cost = OBJECTIVE_PER_TIME Σ t̂; the rows are
    // `Ê ≤ budget / e_cp_ref` and `Q̂ ≤ Q_avail / q_cp_ref`.
    let per_s = l.t_ref / OBJECTIVE_PER_TIME;
    let energy_dual = z[pr.energy_row] * per_s / l.e_cp_ref;
    let charge_dual = z[pr.charge_row] * per_s / l.q_cp_ref;
    let binds = |dual: f64, budget: f64| dual * budget > BIND_ELASTICITY * total_time_s;
    BoundSolution {
        total_time_s,
        energy_j: attacks.iter().map(|a| a.energy_j).sum(),
        charge_c: attacks.iter().map(|a| a.charge_c).sum(),
        attacks,
        energy_budget_binds: binds(energy_dual, budget_j),
        charge_budget_binds: binds(charge_dual, rc.charge_available_c),
        time_per_energy_s_per_j: energy_dual,
        time_per_charge_s_per_c: charge_dual,
        checkpoint_charge_c,
        nodes_m: g.nodes_m.clone(),
        segment_mid_m: g.nodes_m.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect(),
    }
}

/// The least charge, C, that delivers terminal energy `energy_j` in `time_s` from a source of
/// open-circuit voltage `ocv_v` and resistance `r_ohm`: the smaller root of `V q − R q²/t = E`.
fn least_charge_c(ocv_v: f64, r_ohm: f64, energy_j: f64, time_s: f64) -> f64 {
    if energy_j <= 0.0 || time_s <= 0.0 {
        return 0.0;
    }
    let disc = (ocv_v * ocv_v - 4.0 * r_ohm * energy_j / time_s).max(0.0);
    2.0 * energy_j / (ocv_v + disc.sqrt())
}

/// A budget binds when its dual elasticity `(∂T/∂B) · B / T` exceeds this: an extra 1 % of
/// budget would gain more than 1e-6 % of time. Non-binding budgets have duals at the solver's
/// tolerance, binding ones have elasticities of order 0.1.
pub const BIND_ELASTICITY: f64 = 1e-4;
