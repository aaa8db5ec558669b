//! The conic program: variables, scaling, rows. See [`super`] for the formulation.
//!
//! **Variables** (per attack `a`; all scaled to O(1), per unit mass):
//! `b̂_j = b_j / v_ref²` at the N + 1 nodes, and per segment `i`:
//! `ŵ` (mean of `v²` over the segment, `/ v_ref²`), `ĉ ≤ √ŵ` (`/ v_ref`), `t̂` (time,
//! `/ (h/v_ref)`), `Ŵ` (tractive work, `/ (m a_ref h)`, `a_ref` the road load per unit mass at `v_ref`),
//! `q̂` (charge, `/ (I_cap h/v_ref)`),
//! `ẑ ≥ q̂²/t̂` (`∫ I² dt`, `/ (I_cap² h/v_ref)`), `r̂ ≥ |ŵ − m̄|` (the deviation of the mean from
//! the nodes), `ŝ_on` (`/ h`), `t̂_on`, `D̂_on`, `D̂_off` (`∫ v ds` on and off, `/ (h v_ref)`),
//! `Ê_cu` (copper energy), `û₂ ≥ Ŵ²/t̂_on`, `q̂_on` (charge drawn while the wheel is driven,
//! `ẑ ≥ q̂_on²/t̂_on`); per gear its work `Ŵ_g`, on-distance `ŝ_g`,
//! `∫ v ds` `D̂_g`, on-time `t̂_g` and `û_g ≥ Ŵ_g²/D̂_g`. After all attacks, one triple per SOC
//! checkpoint: cumulative charge, energy and `∫ I² dt`, each over its own reference; then per
//! attack the breaker's node heats at the chunk boundaries (`/ H`) and their integrals.

use super::conic::{Affine, ConicBuilder, ConicData, RowRef};
use super::grid::Grid;
use super::limits::RelaxedCar;
use super::{BoundSettings, BoundStart};

/// Bounds on the cumulative charge drawn at the SOC checkpoints (in time order over the
/// attacks), C: one piece of a partition of the races. A missing entry, a floor of 0 and an
/// infinite ceiling mean no bound.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChargeBox {
    /// Least charge drawn by each checkpoint, C.
    pub lower_c: Vec<f64>,
    /// Most charge drawn by each checkpoint, C.
    pub upper_c: Vec<f64>,
    /// Longest race, s: only the races at most this long (`None`: all).
    pub max_time_s: Option<f64>,
}

/// Offsets of the segment variables inside an attack's block.
pub(crate) mod var {
    pub const W2: usize = 0;
    pub const C: usize = 1;
    pub const T: usize = 2;
    pub const WORK: usize = 3;
    pub const Q: usize = 4;
    pub const Z: usize = 5;
    pub const DEV: usize = 6;
    pub const S_ON: usize = 7;
    pub const T_ON: usize = 8;
    pub const D_ON: usize = 9;
    pub const D_OFF: usize = 10;
    pub const CU: usize = 11;
    pub const U2: usize = 12;
    pub const Q_ON: usize = 13;
    /// Variables of every segment; then [`PER_GEAR`] per gear.
    pub const BASE: usize = 14;
    /// Variables per gear.
    pub const PER_GEAR: usize = 5;
    /// Offset of gear `g`'s work (`j = 0`), on-distance (1), `∫ v ds` (2), on-time (3) and
    /// `û_g ≥ Ŵ_g²/D̂_g` (4).
    pub const fn gear(g: usize, j: usize) -> usize {
        BASE + PER_GEAR * g + j
    }
}

/// Where every variable lives, and the reference values that scale them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    /// Segments per lap.
    pub n: usize,
    /// Attacks.
    pub attacks: usize,
    /// Variables per attack.
    pub block: usize,
    /// Variables per segment.
    pub per_segment: usize,
    /// First checkpoint variable.
    pub checkpoint_base: usize,
    /// Checkpoints (over all attacks, in time order).
    pub checkpoints: usize,
    /// Reference speed, m/s.
    pub v_ref: f64,
    /// Reference time `h / v_ref`, s.
    pub t_ref: f64,
    /// Reference energy per segment `m a_ref h`, J.
    pub e_ref: f64,
    /// Reference current, A.
    pub i_ref: f64,
    /// Reference cumulative charge, C.
    pub q_cp_ref: f64,
    /// Reference cumulative energy, J.
    pub e_cp_ref: f64,
    /// Reference cumulative `∫ I² dt`, A²·s.
    pub z_cp_ref: f64,
    /// First breaker variable.
    pub breaker_base: usize,
    /// Segments per breaker chunk.
    pub breaker_per_chunk: usize,
    /// Breaker chunks per attack (0: no breaker variables).
    pub breaker_chunks: usize,
}

impl Layout {
    /// Column of node `j` of attack `a`.
    pub fn node(&self, a: usize, j: usize) -> usize {
        a * self.block + j
    }

    /// Column of variable `k` (see [`var`]) of segment `i` of attack `a`.
    pub fn seg(&self, a: usize, i: usize, k: usize) -> usize {
        a * self.block + self.n + 1 + self.per_segment * i + k
    }

    /// Columns of the cumulative (charge, energy, ∫I²) at checkpoint `c`.
    pub fn checkpoint(&self, c: usize) -> (usize, usize, usize) {
        let b = self.checkpoint_base + 3 * c;
        (b, b + 1, b + 2)
    }

    /// Columns of the node heats `(θ̂₁, θ̂₂)` at breaker boundary `k` (0 to `breaker_chunks`) of
    /// attack `a`, in units of the heat limit.
    pub fn heat(&self, a: usize, k: usize) -> (usize, usize) {
        let b = self.breaker_base + a * (4 * self.breaker_chunks + 2) + 2 * k;
        (b, b + 1)
    }

    /// Columns of the node heat integrals `(Θ̂₁, Θ̂₂)` over breaker chunk `k` of attack `a`, in
    /// units of the heat limit × the chunk's reference time.
    pub fn heat_integral(&self, a: usize, k: usize) -> (usize, usize) {
        let b =
            self.breaker_base + a * (4 * self.breaker_chunks + 2) + 2 * (self.breaker_chunks + 1);
        (b + 2 * k, b + 2 * k + 1)
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        let breaker = if self.breaker_chunks == 0 {
            0
        } else {
            self.attacks * (4 * self.breaker_chunks + 2)
        };
        self.breaker_base + breaker
    }
}

/// The assembled program with the rows a sweep or a report needs.
#[derive(Debug, Clone)]
pub(crate) struct Program {
    pub data: ConicData,
    pub layout: Layout,
    /// The energy budget row `Ê_last ≤ budget / e_cp_ref`.
    pub energy_row: usize,
    /// The charge budget row `Q̂_last ≤ 1`.
    pub charge_row: usize,
    /// Segment energy `Ê = Σ coef x̂[var] + energy_t[i] t̂`: the `(var, coef)` pairs.
    pub energy_terms: Vec<(usize, f64)>,
    /// The `t̂` coefficient of each segment's energy.
    pub energy_t: Vec<f64>,
    /// The battery each segment is credited with, `(V̂, R)` in V and Ω, attack by attack.
    pub segment_battery: Vec<(f64, f64)>,
    /// Segments per SOC chunk.
    pub per_chunk: usize,
}

/// Cost per unit of scaled time `t̂`. Clarabel needs fewer iterations with the objective at
/// about a tenth of the number of segments than at the number itself (measured: 45 against 55
/// on a kv40 lap, 28 against 32 on the paper's car).
pub(crate) const OBJECTIVE_PER_TIME: f64 = 0.1;

/// Length of the breaker's chunks, m: its heat limit is checked at their ends. A chunk takes
/// under a second at race speeds, a twentieth of the fast node's time constant: a chunk's
/// cooling is bounded by its heat at the worst moment, and the error grows with its length
/// (kv40 race, 10 m grid: 1300.9 s with 25 m chunks, 1302.4 s with 10 m).
pub(crate) const BREAKER_CHUNK_M: f64 = 10.0;

/// Builds the program for the relaxed car on the grid, within the charge box `cbox` (one piece
/// of the partition of [`super::partition`]; [`ChargeBox::default`] for the whole space).
pub(crate) fn build(
    rc: &RelaxedCar,
    grid: &Grid,
    settings: &BoundSettings,
    energy_budget_j: f64,
    cbox: &ChargeBox,
) -> Program {
    let n = grid.segments.len();
    let h = grid.step_m;
    let attacks = settings.attacks;
    let gears = &rc.gears;
    let per_segment = var::BASE + var::PER_GEAR * gears.len();
    let block = n + 1 + per_segment * n;
    let per_chunk = ((settings.soc_checkpoint_m / h).round() as usize).clamp(1, n);
    let chunks = n.div_ceil(per_chunk);
    let mean_cap = grid.segments.iter().map(|s| s.mean_speed2_max).sum::<f64>() / n as f64;
    let v_ref = mean_cap.sqrt().max(1.0);
    let t_ref = h / v_ref;
    let i_ref = if rc.battery_current_cap_a > 0.0 {
        rc.battery_current_cap_a
    } else {
        1.0
    };
    let lap_time_ref = grid.nodes_m[n] / v_ref;
    // Work per segment in units of the road load at the reference speed, so that the work and
    // energy variables are O(1) (scaled by the kinetic energy they would be O(h/L) and the solver
    // needs twice the iterations).
    let a_ref = rc.drag_n_per_mps2 / rc.mass_kg * v_ref * v_ref
        + rc.rolling_resistance * rc.gravity_mps2
        + 0.01;
    let breaker_per_chunk = ((BREAKER_CHUNK_M / h).round() as usize).clamp(1, n);
    let breaker_chunks = if settings.breaker_heat_limit {
        n.div_ceil(breaker_per_chunk)
    } else {
        0
    };
    let layout = Layout {
        n,
        attacks,
        block,
        per_segment,
        checkpoint_base: attacks * block,
        checkpoints: attacks * chunks,
        v_ref,
        t_ref,
        e_ref: rc.mass_kg * a_ref * h,
        i_ref,
        q_cp_ref: rc.charge_available_c,
        e_cp_ref: rc.energy_available_j,
        z_cp_ref: i_ref * i_ref * lap_time_ref * attacks as f64,
        breaker_base: attacks * block + 3 * attacks * chunks,
        breaker_per_chunk,
        breaker_chunks,
    };
    let l = &layout;
    let mut cb = ConicBuilder::new(l.len());

    let m = rc.mass_kg;
    let m_eff = rc.effective_mass_kg;
    let k_m = rc.drag_n_per_mps2 / m;
    let vw = rc.wind_speed_mps;
    let tail = vw.max(0.0);
    // Constant part of the drag lower bound: k (w − 2 v_w c − v_w²) with a tail wind,
    // k (w + v_w²) with a head wind.
    let wind_const = if vw > 0.0 { -vw * vw } else { vw * vw };
    let v2 = v_ref * v_ref;
    let dt = settings.sim_dt_s;
    let alpha = rc.battery_j_per_wheel_j;
    // The kernel-lag allowances cover work in any gear: the largest α.
    let alpha_lag = gears
        .iter()
        .map(|g| g.battery_j_per_wheel_j)
        .fold(alpha, f64::max);
    let eta_c = rc.controller_efficiency;
    // Copper coefficients after the kernel's lag: each gear's ρ_g/η_c less the same
    // 1.5 α dt / (2 m_eff) (γ = 1); the lowest gear's is the least, and what of the lag it cannot
    // absorb is bounded with F ≤ F_max.
    let lag_copper = 1.5 * alpha_lag * dt / (2.0 * m_eff);
    let copper = rc.copper_w_per_n2 / eta_c - lag_copper;
    let (copper_pos, copper_rest_w) = if copper >= 0.0 {
        (copper, 0.0)
    } else {
        (0.0, -copper * rc.max_tractive_force_n.powi(2))
    };
    // E_cu ≥ Σ_g β_g u_g (see the module docs of the bound, R4).
    let beta_gear: Vec<f64> = gears
        .iter()
        .map(|g| (g.copper_w_per_n2 / eta_c - lag_copper).max(0.0) * l.e_ref / (h * v_ref))
        .collect();
    let v0 = match settings.start {
        BoundStart::Standing => 0.0,
        BoundStart::Flying { speed_mps } => speed_mps,
    };

    // Battery energy of a segment (R4): E = Σ_g (α'_g W_g + φ_g s_g) + E_cu − δ t, with the
    // copper loss E_cu ≥ Σ_g β_g W_g²/D_g and E_cu ≥ κ W²/t_on − ε W (duty limit). The true
    // energy is at least this and is only bounded from above, so the expression stands in for it
    // (it may dip below zero by δ t when coasting, which only loosens the bound).
    let mut energy_terms = vec![(var::CU, 1.0)];
    for (g, gear) in gears.iter().enumerate() {
        energy_terms.push((var::gear(g, 0), gear.emf_j_per_wheel_j));
        energy_terms.push((var::gear(g, 1), gear.friction_j_per_m * h / l.e_ref));
    }
    // The kernel-lag allowance on the friction below is taken at the lowest gear's.
    let friction_max_j_per_m = gears.iter().map(|g| g.friction_j_per_m).fold(0.0, f64::max);
    // δ of the old form (α W − δ t, valid on its own) for the a-priori SOC below.
    let energy_t_apriori: Vec<f64> = grid
        .segments
        .iter()
        .map(|sg| {
            -(alpha_lag * sg.push_n.powi(2) * dt / (4.0 * m_eff) + copper_rest_w) * t_ref / l.e_ref
        })
        .collect();
    // The kernel holds ω from the step's start: the friction energy of a step is at least
    // φ (dx − a⁺ dt τ) over the part τ of the step in the segment.
    let energy_t: Vec<f64> = grid
        .segments
        .iter()
        .zip(&energy_t_apriori)
        .map(|(sg, &old)| {
            old - friction_max_j_per_m * 0.5 * sg.rise_rate_mps2 * dt * t_ref / l.e_ref
        })
        .collect();
    let energy = |a: usize, i: usize| {
        let mut e = Affine::var(l.seg(a, i, var::T), energy_t[i]);
        for &(k, c) in &energy_terms {
            e = e.plus(l.seg(a, i, k), c);
        }
        e
    };
    // The duty-limit copper branch shares the kernel-lag reduction of the lowest-gear branch.
    let copper_share = if rc.copper_w_per_n2 > 0.0 {
        copper_pos * eta_c / rc.copper_w_per_n2
    } else {
        0.0
    };
    // A priori SOC (R5): before node j of attack a the car has spent at least the battery
    // energy of α × the road work of the farthest prefix it has passed (less the kinetic energy
    // it started with), less the kernel-lag allowance δ over a lap's time limit, in each earlier
    // attack and in this one's prefix; so it has drawn at least the charge whose OCV integral is
    // that energy, and its SOC is at most `soc0 − Q/C` there.
    let delta_max_w = energy_t_apriori.iter().fold(0.0f64, |m, &c| m.max(-c)) * l.e_ref / t_ref;
    let allowance_j = if delta_max_w == 0.0 {
        0.0
    } else {
        delta_max_w * settings.lap_time_limit_s
    };
    let ke0 = 0.5 * m_eff * v0 * v0;
    // A tail wind can push a slow car: at most k v_w² per metre.
    let wind_push_n = (-rc.aero_n(0.0)).max(0.0);
    let mut e_lo = Vec::with_capacity(n + 1);
    let (mut prefix, mut farthest) = (0.0f64, 0.0f64);
    e_lo.push(0.0);
    for sg in &grid.segments {
        prefix += sg.road_work_j - wind_push_n * h;
        farthest = farthest.max(prefix);
        // An infinite allowance (no time limit with a lag term) leaves no a-priori energy.
        e_lo.push((alpha * (farthest - ke0).max(0.0) - allowance_j).max(0.0));
    }
    // The box's floors, made monotone: the charge drawn only grows, so a floor at one
    // checkpoint holds at every later one.
    let mut floor_c = vec![0.0f64; attacks * chunks];
    let mut running = 0.0f64;
    for (c, f) in floor_c.iter_mut().enumerate() {
        running = running.max(cbox.lower_c.get(c).copied().unwrap_or(0.0));
        *f = running;
    }
    // Its ceilings likewise: a ceiling at one checkpoint holds at every earlier one.
    let mut ceiling_c = vec![f64::INFINITY; attacks * chunks];
    let mut running = f64::INFINITY;
    for (c, u) in ceiling_c.iter_mut().enumerate().rev() {
        running = running.min(cbox.upper_c.get(c).copied().unwrap_or(f64::INFINITY));
        *u = running;
    }
    let battery = |a: usize, j: usize| {
        let spent = a as f64 * e_lo[n] + e_lo[j];
        let cp = a * chunks + j / per_chunk;
        let before = if cp == 0 { 0.0 } else { floor_c[cp - 1] };
        let q = rc.charge_for_ocv_energy_c(spent).max(before);
        let soc_min = rc.initial_soc - ceiling_c[cp] / rc.capacity_c;
        (
            rc.battery_between(soc_min, rc.initial_soc - q / rc.capacity_c),
            q,
        )
    };
    let lag_c = rc.battery_current_cap_a * settings.sim_dt_s;
    // Per SOC chunk: the a-priori charge drawn by its start and the most it can have drawn, C,
    // and the cut-off lines over that range (R5), shared by the chunk's segments.
    let chunk_cutoff: Vec<_> = (0..attacks * chunks)
        .map(|cp| {
            let q_lo = battery(cp / chunks, (cp % chunks) * per_chunk).1;
            let q_hi = ceiling_c[cp].min(rc.charge_available_c);
            let lines = rc.cutoff_lines(q_lo, q_hi, settings.cutoff_lines, lag_c);
            (q_lo, q_hi, lines)
        })
        .collect();
    let mut segment_battery = Vec::with_capacity(attacks * n);
    let mut cp = 0;
    for a in 0..attacks {
        cb.eq(Affine::var(l.node(a, 0), 1.0).plus_const(-v0 * v0 / v2));
        for j in 1..=n {
            cb.le(Affine::var(l.node(a, j), 1.0).plus_const(-grid.node_speed2_max[j] / v2));
            cb.le(Affine::var(l.node(a, j), -1.0));
        }
        for (i, sg) in grid.segments.iter().enumerate() {
            let col = |k| l.seg(a, i, k);
            let (bi, bj) = (l.node(a, i), l.node(a, i + 1));
            // Work–energy: ½ (m_eff/m) Δb + drag + road ≤ (1 + κ) W + κ h push.
            let kappa = 2.0 * rc.drag_n_per_mps2 * (sg.speed_max_mps + vw.abs()) * dt / m_eff;
            let row = l.e_ref / m;
            let constant =
                (k_m * h * wind_const + sg.road_work_j / m - kappa * h * sg.push_n / m) / row;
            let ke = 0.5 * m_eff / m * v2 / row;
            let balance = Affine::var(bj, ke)
                .plus(bi, -ke)
                .plus(col(var::W2), k_m * h * v2 / row)
                .plus(col(var::C), -2.0 * k_m * h * tail * v_ref / row)
                .plus(col(var::WORK), -(1.0 + kappa))
                .plus_const(constant);
            cb.le(balance);
            // c ≤ √w, t ≥ h/c, mean-v² cap.
            cb.rotated(
                Affine::var(col(var::C), 1.0),
                Affine::var(col(var::W2), 1.0),
                Affine::constant(1.0),
            );
            cb.rotated(
                Affine::constant(1.0),
                Affine::var(col(var::T), 1.0),
                Affine::var(col(var::C), 1.0),
            );
            cb.le(Affine::var(col(var::W2), 1.0).plus_const(-sg.mean_speed2_max / v2));
            // The mean of v² within the tent of the rise and fall rates through the nodes:
            // |w − m̄| ≤ r with Δb² ≤ (A − B) h Δb + A B h² − 2 h (A + B) r, i.e.
            // r ≤ (Δb + B h)(A h − Δb) / (2 h (A + B)); one cone normalised by the half-width of
            // the band (two cones, one per side, cost more solver time than the extra variable).
            let ah = sg.rise_rate_mps2 * h / v2;
            let bh = sg.fall_rate_mps2 * h / v2;
            let sum = (ah + bh).max(1e-12);
            let kt = 0.5 * sum;
            for side in [-1.0, 1.0] {
                let dev = Affine::var(col(var::W2), side)
                    .plus(bi, -0.5 * side)
                    .plus(bj, -0.5 * side)
                    .plus(col(var::DEV), -1.0);
                cb.le(dev);
            }
            let y = Affine::var(bj, ah - bh)
                .plus(bi, -(ah - bh))
                .plus(col(var::DEV), -2.0 * sum)
                .plus_const(ah * bh)
                .scaled(1.0 / (kt * kt));
            cb.rotated(
                Affine::var(bj, 1.0 / kt).plus(bi, -1.0 / kt),
                y,
                Affine::constant(1.0),
            );
            // Tractive force: 0 ≤ F ≤ F_max, and F > 0 only on the on-distance s_on ≤ h
            // (the hub freewheels: no regeneration).
            cb.le(Affine::var(col(var::WORK), -1.0));
            let f_max = rc.max_tractive_force_n * h / l.e_ref;
            cb.le(Affine::var(col(var::WORK), 1.0).plus(col(var::S_ON), -f_max));
            cb.le(Affine::var(col(var::S_ON), 1.0).plus_const(-1.0));
            cb.le(Affine::var(col(var::S_ON), -1.0));
            // ∫_on v ds ≤ V s_on, ∫_on v ds + ∫_off v ds ≤ h c, and the off time
            // t − t_on ≥ (h − s_on)² / ∫_off v ds (Cauchy–Schwarz); scaled, t_ref v_ref = h.
            cb.le(Affine::var(col(var::D_ON), 1.0).plus(col(var::S_ON), -sg.speed_max_mps / v_ref));
            cb.le(Affine::var(col(var::D_ON), 1.0)
                .plus(col(var::D_OFF), 1.0)
                .plus(col(var::C), -1.0));
            cb.le(Affine::var(col(var::T_ON), -1.0));
            cb.rotated(
                Affine::var(col(var::S_ON), -1.0).plus_const(1.0),
                Affine::var(col(var::T), 1.0).plus(col(var::T_ON), -1.0),
                Affine::var(col(var::D_OFF), 1.0),
            );
            let (bat, _) = battery(a, i);
            // The cut-off current falls with the charge drawn: q ≤ t g(Q) with Q the charge
            // drawn before the segment, at least the cumulative charge Q_c at the start of its
            // SOC chunk (g is non-increasing). For each line α − β Q ≥ g(Q) over the chunk's
            // a-priori range, with t Q_c ≥ t_lo Q_c + Q_lo t − t_lo Q_lo (McCormick; t ≥ t_lo at
            // the ceiling, Q_c ≥ Q_lo a priori): q ≤ (α − β Q_lo) t − β t_lo (Q_c − Q_lo).
            let cp_seg = a * chunks + i / per_chunk;
            let (q_lo, q_hi, lines) = &chunk_cutoff[cp_seg];
            let (q_lo, q_hi) = (*q_lo, *q_hi);
            let t_lo = h / sg.mean_speed2_max.sqrt();
            for &(alpha_a, beta) in lines {
                if alpha_a - beta * q_hi >= bat.current_a {
                    continue;
                }
                let at_lo = alpha_a - beta * q_lo;
                let k = beta * t_lo / (i_ref * t_ref);
                let mut row = Affine::var(col(var::Q), 1.0)
                    .plus(col(var::T), -at_lo.max(0.0) / i_ref)
                    .plus_const(-k * q_lo);
                if cp_seg > 0 {
                    row = row.plus(l.checkpoint(cp_seg - 1).0, k * l.q_cp_ref);
                }
                cb.le(row);
            }
            segment_battery.push((bat.ocv_v, bat.resistance_ohm));
            // Gears (R4): the segment's work, on-distance, ∫_on v ds and on-time split over the
            // gears, W = Σ W_g, s_on = Σ s_g, D_on = Σ D_g, Σ t_g ≤ t_on, with D_g t_g ≥ s_g²
            // (Cauchy–Schwarz). In gear g the motor current is at most
            // (V̂ − K_e ω)/(R_a + R/η_c) (the duty limit), ω = (ω/v) v₀ at the step-start speed
            // v₀ ≥ v − a⁺ dt: the force is at most A_g − B_g v, so W_g ≤ A'_g s_g − B_g D_g, and
            // there is no torque above the speed v_g = V̂/(K_e ω/v) + a⁺ dt: D_g ≤ v_g s_g.
            // W_g ≤ F_max,g s_g; copper E_cu ≥ Σ β_g u_g, u_g ≥ W_g²/D_g (Cauchy–Schwarz).
            let mut sum_w = Affine::var(col(var::WORK), -1.0);
            let mut sum_s = Affine::var(col(var::S_ON), -1.0);
            let mut sum_d = Affine::var(col(var::D_ON), -1.0);
            let mut on_time = Affine::var(col(var::T_ON), -1.0);
            let mut copper_row = Affine::var(col(var::CU), -1.0);
            let rise_mps = 0.5 * sg.rise_rate_mps2 * dt;
            let circuit_ohm = rc.armature_resistance_ohm + bat.resistance_ohm / eta_c;
            for (g, gear) in gears.iter().enumerate() {
                let [w, s_g, d, t_g, u] = [0, 1, 2, 3, 4].map(|j| col(var::gear(g, j)));
                let top_mps =
                    (bat.ocv_v / gear.back_emf_v_per_mps + rise_mps).min(sg.speed_max_mps);
                let f_g = rc.max_motor_torque_nm * gear.force_per_nm * h / l.e_ref;
                // Force line: F ≤ f a ((V̂ − K_e (ω/v) v₀)/R_c − I₀), row scaled by A_g (none
                // without resistance: the top speed is then the whole limit).
                if circuit_ohm > 1e-9 {
                    let fa = gear.force_per_nm * rc.torque_slope_nm_per_a;
                    let b_g = fa * gear.back_emf_v_per_mps / circuit_ohm;
                    let a_g =
                        fa * (bat.ocv_v / circuit_ohm - rc.friction_current_a) + b_g * rise_mps;
                    if a_g > 0.0 {
                        cb.le(Affine::var(w, l.e_ref / (a_g * h))
                            .plus(s_g, -1.0)
                            .plus(d, b_g * v_ref / a_g));
                    } else {
                        // No current in this gear at all.
                        cb.le(Affine::var(w, 1.0));
                    }
                }
                sum_w = sum_w.plus(w, 1.0);
                sum_s = sum_s.plus(s_g, 1.0);
                sum_d = sum_d.plus(d, 1.0);
                on_time = on_time.plus(t_g, 1.0);
                copper_row = copper_row.plus(u, beta_gear[g]);
                cb.le(Affine::var(w, -1.0));
                cb.le(Affine::var(s_g, -1.0));
                cb.le(Affine::var(w, 1.0).plus(s_g, -f_g));
                cb.le(Affine::var(d, 1.0).plus(s_g, -top_mps / v_ref));
                cb.rotated(
                    Affine::var(w, 1.0),
                    Affine::var(u, 1.0),
                    Affine::var(d, 1.0),
                );
                // D̂_g t̂_g ≥ ŝ_g² (scaled: h v_ref · h/v_ref = h²).
                cb.rotated(
                    Affine::var(s_g, 1.0),
                    Affine::var(d, 1.0),
                    Affine::var(t_g, 1.0),
                );
            }
            cb.eq(sum_w);
            cb.eq(sum_s);
            cb.eq(sum_d);
            cb.le(on_time);
            cb.le(copper_row);
            let kappa_w = copper_share * rc.duty_copper_v2_per_w / bat.ocv_v.powi(2);
            let kappa_u = kappa_w * l.e_ref / t_ref;
            let eps = kappa_w * sg.rise_rate_mps2 * dt * rc.max_tractive_force_n;
            cb.rotated(
                Affine::var(col(var::WORK), 1.0),
                Affine::var(col(var::U2), 1.0),
                Affine::var(col(var::T_ON), 1.0),
            );
            cb.le(Affine::var(col(var::U2), kappa_u)
                .plus(col(var::WORK), -eps)
                .plus(col(var::CU), -1.0));
            // Current cap q ≤ I_cap t and charge V̂ q ≥ E + R_min ∫I² (∫I² ≥ q²/t below), with
            // the battery at its most favourable below the a-priori SOC. Together they imply the
            // power cap E ≤ (V̂ I_cap − R_min I_cap²) t, which is therefore not a row of its own
            // (a duplicate active row slows the solver down).
            cb.le(Affine::var(col(var::Q), 1.0).plus(col(var::T), -bat.current_a / i_ref));
            let charge = Affine::var(col(var::Q), -1.0)
                .plus(col(var::Z), bat.resistance_ohm * i_ref / bat.ocv_v)
                .add(&energy(a, i).scaled(l.e_ref / (bat.ocv_v * i_ref * t_ref)));
            cb.le(charge);
            cb.rotated(
                Affine::var(col(var::Q), 1.0),
                Affine::var(col(var::Z), 1.0),
                Affine::var(col(var::T), 1.0),
            );
            // The current flows while the wheel is driven, but for what the motor draws below
            // its zero-torque current while the hub freewheels: q_on ≥ q − I_off (t − t_on) is
            // drawn within t_on, so ∫I² dt ≥ q_on²/t_on.
            let i_off = rc.off_current_a / i_ref;
            cb.le(Affine::var(col(var::Q_ON), -1.0));
            cb.le(Affine::var(col(var::Q), 1.0)
                .plus(col(var::Q_ON), -1.0)
                .plus(col(var::T), -i_off)
                .plus(col(var::T_ON), i_off));
            cb.rotated(
                Affine::var(col(var::Q_ON), 1.0),
                Affine::var(col(var::Z), 1.0),
                Affine::var(col(var::T_ON), 1.0),
            );
        }
        // The simulator's time limit: a slower lap does not finish.
        if settings.lap_time_limit_s.is_finite() {
            let norm = 1.0 / n as f64;
            let mut e = Affine::constant(-settings.lap_time_limit_s / t_ref * norm);
            for i in 0..n {
                e = e.plus(l.seg(a, i, var::T), norm);
            }
            cb.le(e);
        }
        // Breaker (R6): the two nodes' heat equations integrated exactly over each chunk,
        // τ (θ_end − θ_start) = w ∫k² dt − ∫θ dt, with θ₁ + θ₂ ≤ H at the chunk boundaries and
        // ∫(θ₁ + θ₂) dt ≤ H t over the chunk. Heats in units of H; heat integrals in units of
        // H × (segments in the chunk × t_ref).
        if l.breaker_chunks > 0 {
            let hmax = rc.breaker_heat_max;
            let (tau1, tau2) = rc.breaker_time_constants_s;
            let share = rc.breaker_fast_share;
            let (h1, h2) = l.heat(a, 0);
            if a == 0 {
                let (f0, s0) = rc.breaker_initial;
                cb.eq(Affine::var(h1, 1.0).plus_const(-f0 / hmax));
                cb.eq(Affine::var(h2, 1.0).plus_const(-s0 / hmax));
            } else {
                let (d1, d2) = rc.breaker_rest_decay;
                let (p1, p2) = l.heat(a - 1, l.breaker_chunks);
                cb.eq(Affine::var(h1, 1.0).plus(p1, -d1));
                cb.eq(Affine::var(h2, 1.0).plus(p2, -d2));
            }
            for k in 0..l.breaker_chunks {
                let segs = k * l.breaker_per_chunk..((k + 1) * l.breaker_per_chunk).min(n);
                let m_ref = segs.len() as f64 * t_ref;
                let (a1, a2) = l.heat(a, k);
                let (b1, b2) = l.heat(a, k + 1);
                let (i1, i2) = l.heat_integral(a, k);
                // ∫k² dt over the chunk, in units of H m_ref, per scaled ẑ.
                let k2 = i_ref * i_ref * t_ref / (rc.breaker_string_a2 * hmax * m_ref);
                let mut fast = Affine::var(b1, tau1 / m_ref)
                    .plus(a1, -tau1 / m_ref)
                    .plus(i1, 1.0);
                let mut slow = Affine::var(b2, tau2 / m_ref)
                    .plus(a2, -tau2 / m_ref)
                    .plus(i2, 1.0);
                let mut cool = Affine::var(i1, 1.0).plus(i2, 1.0);
                for i in segs.clone() {
                    fast = fast.plus(l.seg(a, i, var::Z), -share * k2);
                    slow = slow.plus(l.seg(a, i, var::Z), -(1.0 - share) * k2);
                    cool = cool.plus(l.seg(a, i, var::T), -t_ref / m_ref);
                }
                // Each node's heat inside the chunk is at most M = θ_start + w ∫k² dt/τ (the
                // heating alone) and at most H, so ∫θ dt ≤ t min(M, H); with t ≥ t_lo, the chunk's
                // time at the speed ceiling, t min(M, H) ≤ H t − t_lo (H − M) (McCormick).
                let t_lo: f64 = segs
                    .clone()
                    .map(|i| h / grid.segments[i].mean_speed2_max.sqrt())
                    .sum();
                for (theta, integral, w_j, tau_j) in
                    [(a1, i1, share, tau1), (a2, i2, 1.0 - share, tau2)]
                {
                    let mut row = Affine::var(integral, 1.0)
                        .plus(theta, -t_lo / m_ref)
                        .plus_const(t_lo / m_ref);
                    for i in segs.clone() {
                        row = row
                            .plus(l.seg(a, i, var::T), -t_ref / m_ref)
                            .plus(l.seg(a, i, var::Z), -t_lo * w_j * k2 / tau_j);
                    }
                    cb.le(row);
                    // Without heating the node decays from its start value, so
                    // ∫θ dt ≥ θ_start τ (1 − e^{−t/τ}) ≥ θ_start τ (1 − e^{−t_lo/τ}).
                    let decay = tau_j * (1.0 - (-t_lo / tau_j).exp());
                    cb.le(Affine::var(theta, decay / m_ref).plus(integral, -1.0));
                }
                cb.eq(fast.scaled(m_ref / tau1));
                cb.eq(slow.scaled(m_ref / tau2));
                cb.le(cool);
                cb.le(Affine::var(b1, 1.0).plus(b2, 1.0).plus_const(-1.0));
                for c in [b1, b2, i1, i2] {
                    cb.le(Affine::var(c, -1.0));
                }
            }
        }
        // SOC checkpoints: cumulative sums, then the OCV-integral tangents.
        let tangents = rc.ocv_tangents();
        for c in 0..chunks {
            let (qc, ec, zc) = l.checkpoint(cp);
            let (mut eq_q, mut eq_e, mut eq_z) = (
                Affine::var(qc, 1.0),
                Affine::var(ec, 1.0),
                Affine::var(zc, 1.0),
            );
            if cp > 0 {
                let (pq, pe, pz) = l.checkpoint(cp - 1);
                eq_q = eq_q.plus(pq, -1.0);
                eq_e = eq_e.plus(pe, -1.0);
                eq_z = eq_z.plus(pz, -1.0);
            }
            for i in c * per_chunk..((c + 1) * per_chunk).min(n) {
                eq_q = eq_q.plus(l.seg(a, i, var::Q), -i_ref * t_ref / l.q_cp_ref);
                eq_e = eq_e.add(&energy(a, i).scaled(-l.e_ref / l.e_cp_ref));
                eq_z = eq_z.plus(l.seg(a, i, var::Z), -i_ref * i_ref * t_ref / l.z_cp_ref);
            }
            cb.eq(eq_q);
            cb.eq(eq_e);
            cb.eq(eq_z);
            if let Some(&lo) = cbox.lower_c.get(cp).filter(|&&v| v > 0.0) {
                cb.le(Affine::var(qc, -1.0).plus_const(lo / l.q_cp_ref));
            }
            if let Some(&hi) = cbox.upper_c.get(cp).filter(|v| v.is_finite()) {
                cb.le(Affine::var(qc, 1.0).plus_const(-hi / l.q_cp_ref));
            }
            for &(qk, phik, slope) in &tangents {
                let tangent = Affine::var(ec, 1.0)
                    .plus(zc, rc.resistance_min_ohm * l.z_cp_ref / l.e_cp_ref)
                    .plus(qc, -slope * l.q_cp_ref / l.e_cp_ref)
                    .plus_const(-(phik - slope * qk) / l.e_cp_ref);
                cb.le(tangent);
            }
            cp += 1;
        }
    }
    if let Some(cap) = cbox.max_time_s.filter(|c| c.is_finite()) {
        let norm = 1.0 / (n * attacks) as f64;
        let mut e = Affine::constant(-cap / t_ref * norm);
        for a in 0..attacks {
            for i in 0..n {
                e = e.plus(l.seg(a, i, var::T), norm);
            }
        }
        cb.le(e);
    }
    let (q_last, e_last, _) = l.checkpoint(cp - 1);
    let charge_row = cb.le(Affine::var(q_last, 1.0).plus_const(-1.0));
    let energy_row = cb.le(Affine::var(e_last, 1.0).plus_const(-energy_budget_j / l.e_cp_ref));

    let mut q = vec![0.0; l.len()];
    for a in 0..attacks {
        for i in 0..n {
            q[l.seg(a, i, var::T)] = OBJECTIVE_PER_TIME;
        }
    }
    let data = cb.assemble(q);
    let row = |r: RowRef| data.row(r);
    let (energy_row, charge_row) = (row(energy_row), row(charge_row));
    Program {
        data,
        layout,
        energy_row,
        charge_row,
        energy_terms,
        energy_t,
        segment_battery,
        per_chunk,
    }
}
