//! A convex lower bound on lap and race time, solved with clarabel.
//!
//! The minimum-time problem over a distance grid in `b = v²` (Lipp & Boyd, "Minimum-time speed
//! optimisation over a fixed path", 2014), with the energy budget, the ohmic losses of motor and
//! battery, the battery-current cap, the breaker's heat and the discrete gears relaxed to their
//! continuous envelope. Its optimal value is a **valid lower bound**: no strategy the simulator
//! can drive with the same car finishes the attacks faster. Its speed profile seeds the searches.
//!
//! # What "valid" means
//!
//! Take any race the simulator runs (the kernel of [`crate::sim::step()`] at step `dt =
//! sim_dt_s`): `attacks` laps from the start condition, every attack finished, the breaker never
//! tripped nor above the heat margin, the battery current never above [`BoundSettings::battery_current_cap_a`], the final
//! SOC at or above the reserve, a flying start no faster than the bound's. Read off that race, on
//! each grid segment, the node values `b_j = v(s_j)²`, the mean `w` of `v²` over the segment, its
//! square root `c`, the time `t`, the tractive work `W`, the distance and time with tractive
//! force (`s_on`, `t_on`), `∫ v ds` on and off, the battery energy `E`, charge `q` and
//! `∫ I² dt`; per chunk the breaker's node heats and their time integrals. Every constraint below holds for those numbers, so the race is a feasible point of
//! the program with objective equal to its time; the program's optimum can only be lower. Each
//! relaxation below is a step in that argument.
//!
//! # Formulation and relaxations
//!
//! Grid: `N = ⌈L / h⌉` equal segments no longer than `h` (default 5 m). Per segment `i`
//! (between nodes `i` and `i + 1`) and attack:
//!
//! - **R1 time.** `t ≥ h / c`, `c ≤ √w` (two cones). By Jensen the mean of `1/v` over distance is
//!   at least `1/mean(v) ≥ 1/√mean(v²)`, so the segment's true time is at least `h/√w`. Lipp &
//!   Boyd's `2h/(√b_i + √b_{i+1})` is exact for constant acceleration but is not a bound when the
//!   speed varies inside a segment; this form is, and it is exact at constant speed. At the optimum
//!   `c = √w`, since a larger `c` only helps.
//! - **R2 work–energy, exact.** `½ m_eff (b_{i+1} − b_i) + D + R ≤ W`: the slack is brake work
//!   (the bound may brake anywhere). Drag `D = k h w` exactly (with a wind, the lower bounds
//!   `k h (w − 2 v_w c − v_w²)` for a tail wind and `k h (w + v_w²)` for a head wind). The road
//!   work `R` (grade and rolling) is exact on the piecewise-linear profile. The kernel holds each
//!   step's forces from the step's start: its drag is lower by at most `κ (W + h F_push)` with
//!   `κ = 2 k (V + |v_w|) dt / m_eff` (the speed gained inside a step is at most `a⁺ dt`), and
//!   its road work is at least `∫ min F_road` over one step's length behind ([`grid`]); both
//!   corrections are in the constraint. The freewheel is kept: `0 ≤ W ≤ F_max h`.
//! - **R3 motor.** `T ≤ k_T I_m`, `k_T` the largest torque per ampere on the map up to the motor
//!   current limit, and `T ≤ T_max`, so `F ≤ F_max = T_max` × the lowest gear's force per N·m
//!   ([`limits`]). Also `T ≤ a (I_m − I₀)`, an affine bound of the map (for the DC map `a = K_t`,
//!   `I₀` its no-load current), so a motor that gives torque draws at least `I₀` more than
//!   `T/a`. The force is positive only on the on-distance `s_on ≤ h` of the segment:
//!   `W ≤ F_max s_on`; its on-time is `t_on = t − t_off` with the off time
//!   `t_off ≥ (h − s_on)²/∫_off v ds` (Cauchy–Schwarz) and
//!   `∫_on v ds ≤ V s_on`, `∫_on v ds + ∫_off v ds ≤ h c` (`V` the segment's ceiling).
//!   Pulse-and-glide is in this set (any `s_on`), so friction is charged per metre driven with
//!   torque rather than at the pulse-at-the-current-limit rate of `k_T`.
//! - **R4 losses, gear by gear.** The segment's tractive work, on-distance, `∫_on v ds` and
//!   on-time split over the gears the race used: `W = Σ W_g`, `s_on = Σ s_g`,
//!   `D_on = Σ D_g`, `Σ t_g ≤ t_on`, with `D_g t_g ≥ s_g²` (Cauchy–Schwarz) — any split, as the
//!   shifts may fall anywhere. In gear `g` (motor speed `ω = n_g v`, wheel force per N·m `f_g`,
//!   efficiency `η_g`) the motor's electrical power `K_e ω I + R_a I²` is bounded by: the EMF
//!   of `T/a`, `α'_g = K_e/(a η_g η_c)` per joule of wheel work; the EMF of `I₀`,
//!   `φ_g = K_e I₀ n_g/η_c` per metre of `s_g`; the copper `R_a (T/k_T)²` (valid since
//!   `T/a + I₀ ≥ T/k_T` up to `T_max`), `β_g ∫_g F² dt ≥ β_g W_g²/D_g` with
//!   `β_g = R_a/(k_T f_g)²`. The duty limit `V_m ≤ V_b` gives, in each gear, at most the current
//!   `(V̂ − K_e ω)/(R_a + R_min/η_c)` (the controller's own limit), hence the force line
//!   `F ≤ A_g − B_g v` and `W_g ≤ A_g s_g − B_g D_g`, and no torque above
//!   `v_g = V̂/(K_e n_g)`: `D_g ≤ v_g s_g`; also `W_g ≤ T_max f_g s_g`. So a gear's efficiency
//!   comes with its friction, its copper and its speed range, and the fast straights pay the
//!   efficiency of the gears that reach them (on kv40, 0.88–0.90 against the direct gear's
//!   0.95). A second copper form holds in any gear: `K_e ω ≤ V_m ≤ V_b ≤ V̂` caps the
//!   reduction at `V̂ r_w/(K_e v)`, so the copper loss is at least `κ (F v)²` with
//!   `κ = R_a K_e²/(k_T² η_g² η_c V̂²)`, `∫_on κ (F v)² dt ≥ κ W²/t_on` (Cauchy–Schwarz; `V̂` the
//!   segment's a-priori OCV). `E_cu` is at least either copper form. Against the nested
//!   efficiency classes this replaced (each term at its own best gear), the kv40 race bound
//!   rises 1.8 % on a 10 m grid (1254.9 → 1279.8 s at 9.2 A) for twice the variables.
//!   The controller's power balance is exact. Kernel lag: the kernel integrates power at the
//!   step-start speed while the work uses the step's mean speed; the EMF difference,
//!   `F (F − R) h²/(2 m_eff)` per step, is absorbed into slightly smaller copper coefficients
//!   (both forms, in the same proportion) and a term `−δ t`, `δ = α F_push² dt/(4 m_eff)`, with
//!   `α` at the worst gear efficiency (each step's work is at least its lag); the
//!   friction of a step is at least `φ (dx − a⁺ dt τ)` over its part `τ` in the segment (into
//!   `δ`, at the lowest gear's `φ`); the force line and the top speeds hold at the step-start
//!   speed `v₀ ≥ v − a⁺ dt`; and `(F v₀)² ≥ (F v̄)² − 2 a⁺ dt F² v̄` takes `2 κ a⁺ dt F_max W`
//!   off the duty form.
//! - **R5 battery.** The open-circuit voltage and the resistance are taken at their most
//!   favourable values `V̂`, `R_min` over the SOC range the segment can be in:
//!   `q ≤ I_cap t`, `V̂ q ≥ E + R_min ∫I²`, `∫I² ≥ q²/t` (Cauchy–Schwarz, a rotated cone);
//!   together they imply the power cap `E ≤ (V̂ I_cap − R_min I_cap²) t`. Current flows while
//!   the wheel is driven but for what the motor draws while the hub freewheels (below the map's
//!   zero-torque current `I_z`, so a battery current at most `I_z/η_c`): the charge
//!   `q_on ≥ q − (I_z/η_c)(t − t_on)` flows within the on-time, and `∫I² ≥ q_on²/t_on` (kv40,
//!   10 m grid, `bound --rules`: race 1296.3 → 1297.8 s). The SOC range of a
//!   segment runs from the reserve to an *a-priori* upper bound: before it the car has at least
//!   paid `α` × the road work of the farthest point passed (less its starting kinetic energy) in
//!   this attack and in every earlier one, so it has drawn at least the charge whose OCV integral
//!   is that energy. The cut-off voltage (or the controller's low-voltage cutback, when it is
//!   higher: it holds every step's current to `(V_oc − V_cb)/R`) and the controller's
//!   maximum-power clamp lower `I_cap`.
//!   At checkpoints every `soc_checkpoint_m` the cumulative energy and ohmic loss are at most the
//!   OCV integral of the cumulative charge, concave in the charge, by its tangents ([`limits`]).
//!   (The program may overstate the charge it draws, the charge relation being an inequality, so
//!   these bind with the charge budget rather than on the power.) Budgets: the charge between
//!   the initial and the reserve SOC, and the terminal energy (default: the OCV integral over that
//!   range, which no race can exceed).
//! - **R6 breaker.** The thermal limit becomes the pointwise battery-current cap (a setting that
//!   must be at least the largest cap any strategy uses; the controller's limit by default) and
//!   the breaker's two heat equations `τ_j θ_j' = w_j k² − θ_j`, integrated exactly over chunks
//!   of about 10 m: `τ_j (θ_j(end) − θ_j(start)) = w_j ∫k² dt − Θ_j`, `Θ_j = ∫θ_j dt ≥ 0`, with
//!   `θ ≥ 0`, `θ₁ + θ₂ ≤ H` at the chunk ends (a counted race never exceeds the heat margin
//!   `H = margin × k_u²` of [`BoundSettings::breaker_heat_margin`], so nor do its node heats)
//!   and `Θ₁ + Θ₂ ≤ H t` over the chunk. Inside a chunk each node's heat is at most
//!   `M_j = θ_j(start) + w_j ∫k² dt/τ_j` (its heating alone) and at most `H`, so
//!   `Θ_j ≤ t min(M_j, H) ≤ H t − t_lo (H − M_j)` (McCormick, with `t ≥ t_lo` the chunk's time
//!   at the speed ceiling): without it a chunk could claim to cool at the rate of a full breaker
//!   while its heat is low (kv40 lap, 10 m grid: 398.6 → 405.2 s). Without heating a node
//!   only decays from its start value, so `Θ_j ≥ θ_j(start) τ_j (1 − e^{−t_lo/τ_j})`: with the
//!   row on the sum, a chunk cannot put all its cooling on the fast node while the slow one is
//!   warm (kv40 race, 10 m grid, `bound --rules`: 1297.8 → 1300.9 s; 10 m chunks instead of
//!   25 m, 1302.4 s; the lap 412.4 → 416.3 s with all three changes). The first attack starts from
//!   the initial heat; each
//!   later one from the previous attack's end heat cooled over the rest
//!   (`θ_j e^{−rest/τ_j}`, exact with no current; an infinite rest, the default, starts every
//!   attack cold). Only the heat limit at chunk ends and the bounds on `∫θ dt` are relaxed.
//! - **R7 speed ceiling.** The driver brakes only above the cornering envelope, and a simulated
//!   car can exceed it (the brakes respond in `τ` and are capped, and the driver may still be
//!   pushing). The envelope therefore enters only through the ceiling `V(s)`: the fastest any
//!   strategy can be at `s`, integrated conservatively from the car's largest acceleration
//!   including the automatic brakes and the kernel's lag ([`grid`]). Caps: `b_j ≤ V(s_j)²`,
//!   `w ≤ mean V²`.
//! - **R8 inside a segment.** `v²` rises with distance at most at `A = 2 a_max` and falls at most
//!   at `B = 2 d_max` (force limit, road, drag at the ceiling, brakes where they can act), so it
//!   stays in the tent through the nodes and
//!   `|w − (b_i + b_{i+1})/2| ≤ r`, `r ≤ (Δb + Bh)(Ah − Δb)/(2h(A+B))` (one cone). Without this
//!   the segment mean would be free of the nodes' kinetic energy. The band is `O(h)`: the source
//!   of the grid dependence.
//! - **R9 dropped.** The PID driver (any speed profile is allowed), the gear-shift thresholds and
//!   timing (any gear at any time, the best one per term), the stall limit. Kept: the
//!   simulator's lap time limit (`Σ t ≤ T_lim` per attack: a slower lap does not finish), which
//!   also keeps `−δ t` of R4 from growing on an absurdly slow lap.
//! - **Race.** The attacks share the budgets and the SOC checkpoints run through them in order;
//!   each attack starts from the same start condition; the breaker's heat runs through them with
//!   the rests (R6).
//!
//! **The cut-off voltage as a function of the charge drawn.** Every step has
//! `I ≤ g(Q) = (V_oc − V_cut)/R` at the charge `Q` drawn before it, and `g` falls from 11 A to
//! 1 A over the kv40 pack. Per segment this is `q ≤ t g(Q_c)` with `Q_c` the cumulative charge
//! at the start of the segment's SOC chunk (`g` made non-increasing), bilinear in the segment
//! time and the cumulative charge. The program holds, for four tangents `α − β Q ≥ g(Q)` of
//! `g`'s concave envelope over the chunk's a-priori range `[Q_lo, Q_hi]`
//! ([`RelaxedCar::cutoff_lines`]), its McCormick envelope at the segment's shortest time
//! `t_lo` (at the speed ceiling): `q ≤ (α − β Q_lo) t − β t_lo (Q_c − Q_lo)`. So a race that has
//! drawn more than the a-priori charge pays for it in current, in proportion to `t_lo/t`
//! (on kv40's race at 9.2 A, 20 m grid: 1266.3 → 1282.8 s with the breaker rows of R6; two
//! lines give 1282.2 s, six 1283.1 s but a less accurate solve at 5 A). Two other valid
//! convex forms were measured and do not bind on kv40: a budget on the charge drawn above each of
//! 8 current levels, and the least time to draw the cumulative charge at the largest rate. The
//! program also takes it in through the a-priori SOC per segment (R5) and through floors and
//! ceilings on the cumulative charge at the checkpoints ([`ChargeBox`]): [`tighten`] puts in the
//! floors that every race within a time cap must clear (on kv40's race: 1328.2 s on the 20 m
//! grid after 106 solves), and [`partition`] splits the races on floors and ceilings and takes the
//! least bound over the pieces (before the per-gear losses: 1225.5 s → 1252.8 s after 39
//! solves).
//!
//! Not covered: rounding, and the solver's tolerances (duality gap 1e-6), both far below every
//! modelling margin above. The kernel-lag corrections are for `sim_dt_s`; set it to the step the
//! compared simulations use (0 gives the bound of the continuous model).
//!
//! # Scaling
//!
//! Variables are per unit mass and scaled to O(1): speeds by a reference speed `v_ref` (the rms of
//! the ceiling), times by `h / v_ref`, work and energy per segment by `m a_ref h` with `a_ref` the
//! road load per unit mass at `v_ref`, currents by the cap, cumulative quantities by their
//! budgets. Plain SI scaling converges badly, and energies in units of the kinetic energy took
//! twice the iterations.

mod conic;
pub mod grid;
pub mod limits;
pub mod partition;
mod problem;
mod result;
mod settings;
mod solve;
pub mod tighten;

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

use crate::model::Car;
use crate::model::track::Track;

pub use grid::Grid;
pub use limits::RelaxedCar;
pub use problem::ChargeBox;
pub use result::{AttackBound, BoundResult, BoundSolution, BoundStatus};
pub use settings::{BoundSettings, BoundStart};
pub use solve::{BIND_ELASTICITY, SOLVER_GAP};

/// Bad input to the bound (solver outcomes are data: see [`BoundStatus`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoundError {
    /// A setting is out of range.
    #[error("bound setting {field}: {message}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The car cannot be bounded (e.g. its motor map gives torque without current).
    #[error("bound: {0}")]
    Car(String),
    /// Clarabel rejected the problem data or settings.
    #[error("bound: the solver rejected the problem: {0}")]
    Solver(String),
    /// A budget sweep could not update the solver's data.
    #[error("bound: budget update rejected: {0}")]
    Update(String),
    /// An auxiliary solve (one that has no data outcome of its own) ended without a solution.
    #[error("bound: {what}: the solver ended {status}")]
    Unsolved {
        /// What was being solved.
        what: String,
        /// How the solve ended.
        status: BoundStatus,
    },
}

/// The bound's program for one car, track and settings, ready to solve.
#[derive(Debug, Clone)]
pub struct BoundProblem {
    /// The settings it was built with.
    pub settings: BoundSettings,
    /// The relaxed car.
    pub car: RelaxedCar,
    /// The grid and the speed ceiling.
    pub grid: Grid,
    program: problem::Program,
    build_time_s: f64,
}

impl BoundProblem {
    /// Builds the program: a pure function of the car, the track and the settings.
    pub fn new(car: &Car, track: &Track, settings: &BoundSettings) -> Result<Self, BoundError> {
        Self::in_box(car, track, settings, &ChargeBox::default())
    }

    /// The program restricted to the races whose cumulative charge at the SOC checkpoints lies
    /// in `cbox` (a piece of [`partition`]).
    pub fn in_box(
        car: &Car,
        track: &Track,
        settings: &BoundSettings,
        cbox: &ChargeBox,
    ) -> Result<Self, BoundError> {
        let t0 = Instant::now();
        settings.validate(track)?;
        let rc = RelaxedCar::new(car, settings)?;
        let grid = Grid::new(track, &rc, settings);
        let budget = settings.energy_budget_j.unwrap_or(rc.energy_available_j);
        let program = problem::build(&rc, &grid, settings, budget, cbox);
        Ok(Self {
            settings: settings.clone(),
            car: rc,
            grid,
            program,
            build_time_s: t0.elapsed().as_secs_f64(),
        })
    }

    /// The clarabel data `(P, q, A, b, cones)`: minimise `½xᵀPx + qᵀx` subject to
    /// `Ax + s = b`, `s ∈ cones`.
    #[allow(clippy::type_complexity)]
    pub fn data(
        &self,
    ) -> (
        &CscMatrix<f64>,
        &[f64],
        &CscMatrix<f64>,
        &[f64],
        &[SupportedConeT<f64>],
    ) {
        let d = &self.program.data;
        (&d.p, &d.q, &d.a, &d.b, &d.cones)
    }

    /// The SOC checkpoints in time order: `(attack, distance_m)`, 0-based attack, the distance
    /// from the attack's start, m.
    pub fn checkpoints(&self) -> Vec<(usize, f64)> {
        let l = &self.program.layout;
        let (per_chunk, chunks) = (self.program.per_chunk, l.checkpoints / l.attacks);
        let n = l.n;
        (0..l.attacks)
            .flat_map(|a| {
                (0..chunks).map(move |c| (a, self.grid.nodes_m[((c + 1) * per_chunk).min(n)]))
            })
            .collect()
    }

    /// The least cumulative charge, C, any race of the program (within its box) draws by
    /// checkpoint `c` (an index into [`Self::checkpoints`]); `None` when the program holds no
    /// race.
    pub fn least_checkpoint_charge_c(&self, c: usize) -> Result<Option<f64>, BoundError> {
        solve::least_checkpoint_charge(self, c)
    }

    /// The energy budget the program was built with, J.
    pub fn energy_budget_j(&self) -> f64 {
        self.settings
            .energy_budget_j
            .unwrap_or(self.car.energy_available_j)
    }

    /// Solves the program.
    pub fn solve(&self) -> Result<BoundResult, BoundError> {
        let t0 = Instant::now();
        let mut s = solve::solver(self)?;
        let setup = self.build_time_s + t0.elapsed().as_secs_f64();
        solve::run(self, &mut s, self.energy_budget_j(), setup)
    }

    /// Solves for each energy budget in `budgets_j` (J), reusing one solver: only the budget row
    /// of `b` changes between solves (`update_b`).
    pub fn solve_budgets(&self, budgets_j: &[f64]) -> Result<Vec<BoundResult>, BoundError> {
        for (i, &e) in budgets_j.iter().enumerate() {
            if !(e.is_finite() && e > 0.0) {
                return Err(BoundError::Setting {
                    field: "energy budget",
                    message: format!("budget {i} must be > 0, got {e}"),
                });
            }
        }
        let t0 = Instant::now();
        let mut s = solve::solver(self)?;
        let mut setup = self.build_time_s + t0.elapsed().as_secs_f64();
        let mut b = self.program.data.b.clone();
        let row = self.program.energy_row;
        let scale = self.program.layout.e_cp_ref;
        let mut out = Vec::with_capacity(budgets_j.len());
        for &e in budgets_j {
            b[row] = e / scale;
            s.update_b(&b)
                .map_err(|err| BoundError::Update(err.to_string()))?;
            out.push(solve::run(self, &mut s, e, setup)?);
            setup = 0.0;
        }
        Ok(out)
    }
}

/// Builds and solves the bound for `car` on `track`: a lap (`settings.attacks = 1`) or a race.
pub fn bound(
    car: &Car,
    track: &Track,
    settings: &BoundSettings,
) -> Result<BoundResult, BoundError> {
    BoundProblem::new(car, track, settings)?.solve()
}
