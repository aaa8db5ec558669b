//! The rows of the conic program, one method per family of relaxation rows, in the order the
//! program lists them. See [`crate::opt::bound`] for the formulation.

use super::{BREAKER_CHUNK_M, ChargeBox, Layout, var};
use crate::opt::bound::conic::{Affine, ConicBuilder};
use crate::opt::bound::grid::Grid;
use crate::opt::bound::limits::{BatteryLimits, RelaxedCar};
use crate::opt::bound::{BoundSettings, BoundStart};

/// What the rows of one program share: the relaxed car, the grid, the layout and scaling, and
/// the a-priori battery along the race.
pub(super) struct Rows<'a> {
    pub rc: &'a RelaxedCar,
    pub grid: &'a Grid,
    pub settings: &'a BoundSettings,
    pub cbox: &'a ChargeBox,
    pub layout: Layout,
    pub n: usize,
    pub h: f64,
    pub attacks: usize,
    pub chunks: usize,
    pub per_chunk: usize,
    pub v_ref: f64,
    pub v2: f64,
    pub t_ref: f64,
    pub i_ref: f64,
    pub dt: f64,
    pub m: f64,
    pub m_eff: f64,
    pub k_m: f64,
    pub vw: f64,
    pub tail: f64,
    pub wind_const: f64,
    pub eta_c: f64,
    pub beta_gear: Vec<f64>,
    pub copper_share: f64,
    pub v0: f64,
    pub energy_terms: Vec<(usize, f64)>,
    pub energy_t: Vec<f64>,
    pub e_lo: Vec<f64>,
    pub floor_c: Vec<f64>,
    pub ceiling_c: Vec<f64>,
    pub chunk_cutoff: Vec<ChunkCutoff>,
}

/// Per SOC chunk: the a-priori charge drawn by its start and the most it can have drawn, C, and
/// the cut-off lines `(α, β)` over that range.
pub(super) type ChunkCutoff = (f64, f64, Vec<(f64, f64)>);

impl<'a> Rows<'a> {
    /// Computes the layout, the scaling and the a-priori battery the rows share.
    pub(super) fn new(
        rc: &'a RelaxedCar,
        grid: &'a Grid,
        settings: &'a BoundSettings,
        cbox: &'a ChargeBox,
    ) -> Self {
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
                -(alpha_lag * sg.push_n.powi(2) * dt / (4.0 * m_eff) + copper_rest_w) * t_ref
                    / l.e_ref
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
        let lag_c = rc.battery_current_cap_a * settings.sim_dt_s;
        let mut rows = Rows {
            rc,
            grid,
            settings,
            cbox,
            n,
            h,
            attacks,
            chunks,
            per_chunk,
            v_ref,
            v2,
            t_ref,
            i_ref,
            dt,
            m,
            m_eff,
            k_m,
            vw,
            tail,
            wind_const,
            eta_c,
            beta_gear,
            copper_share,
            v0,
            energy_terms,
            energy_t,
            e_lo,
            floor_c,
            ceiling_c,
            chunk_cutoff: Vec::new(),
            layout,
        };
        // Per SOC chunk: the a-priori charge drawn by its start and the most it can have drawn,
        // C, and the cut-off lines over that range (R5), shared by the chunk's segments.
        let chunk_cutoff: Vec<_> = (0..attacks * chunks)
            .map(|cp| {
                let q_lo = rows.battery(cp / chunks, (cp % chunks) * per_chunk).1;
                let q_hi = rows.ceiling_c[cp].min(rc.charge_available_c);
                let lines = rc.cutoff_lines(q_lo, q_hi, settings.cutoff_lines, lag_c);
                (q_lo, q_hi, lines)
            })
            .collect();
        rows.chunk_cutoff = chunk_cutoff;
        rows
    }

    /// The segment's battery energy as an affine expression of its variables (R4).
    pub(super) fn energy(&self, a: usize, i: usize) -> Affine {
        let l = &self.layout;
        let mut e = Affine::var(l.seg(a, i, var::T), self.energy_t[i]);
        for &(k, c) in &self.energy_terms {
            e = e.plus(l.seg(a, i, k), c);
        }
        e
    }

    /// The battery credited before node `j` of attack `a` (R5), and the a-priori charge drawn
    /// there, C.
    pub(super) fn battery(&self, a: usize, j: usize) -> (BatteryLimits, f64) {
        let (rc, n, chunks, per_chunk) = (self.rc, self.n, self.chunks, self.per_chunk);
        let (e_lo, floor_c, ceiling_c) = (&self.e_lo, &self.floor_c, &self.ceiling_c);
        let spent = a as f64 * e_lo[n] + e_lo[j];
        let cp = a * chunks + j / per_chunk;
        let before = if cp == 0 { 0.0 } else { floor_c[cp - 1] };
        let q = rc.charge_for_ocv_energy_c(spent).max(before);
        let soc_min = rc.initial_soc - ceiling_c[cp] / rc.capacity_c;
        (
            rc.battery_between(soc_min, rc.initial_soc - q / rc.capacity_c),
            q,
        )
    }

    /// The node rows of attack `a`: the start speed and the node speed ceilings.
    pub(super) fn nodes(&self, cb: &mut ConicBuilder, a: usize) {
        let (l, grid, v0, v2, n) = (&self.layout, self.grid, self.v0, self.v2, self.n);
        cb.eq(Affine::var(l.node(a, 0), 1.0).plus_const(-v0 * v0 / v2));
        for j in 1..=n {
            cb.le(Affine::var(l.node(a, j), 1.0).plus_const(-grid.node_speed2_max[j] / v2));
            cb.le(Affine::var(l.node(a, j), -1.0));
        }
    }

    /// The simulator's time limit on attack `a`.
    pub(super) fn time_limit(&self, cb: &mut ConicBuilder, a: usize) {
        let (l, settings, t_ref, n) = (&self.layout, self.settings, self.t_ref, self.n);
        // The simulator's time limit: a slower lap does not finish.
        if settings.lap_time_limit_s.is_finite() {
            let norm = 1.0 / n as f64;
            let mut e = Affine::constant(-settings.lap_time_limit_s / t_ref * norm);
            for i in 0..n {
                e = e.plus(l.seg(a, i, var::T), norm);
            }
            cb.le(e);
        }
    }

    /// The breaker's heat rows of attack `a` (R6).
    pub(super) fn breaker(&self, cb: &mut ConicBuilder, a: usize) {
        let (l, rc, grid, h, t_ref, i_ref, n) = (
            &self.layout,
            self.rc,
            self.grid,
            self.h,
            self.t_ref,
            self.i_ref,
            self.n,
        );
        // Breaker (R6): the two nodes' heat equations integrated exactly over each chunk,
        // τ (θ_end − θ_start) = w ∫k² dt − ∫θ dt, with θ₁ + θ₂ ≤ H at the chunk boundaries and
        // ∫(θ₁ + θ₂) dt ≤ H t over the chunk. Heats in units of H; heat integrals in units of
        // H × (segments in the chunk × t_ref).
        if l.breaker_chunks > 0 {
            let hmax = rc.max_breaker_heat_k2;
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
    }

    /// The SOC checkpoints of attack `a`, numbered on from `cp`: cumulative sums, then the
    /// OCV-integral tangents.
    pub(super) fn checkpoints(&self, cb: &mut ConicBuilder, a: usize, next: &mut usize) {
        let (l, rc, cbox, n, chunks, per_chunk) = (
            &self.layout,
            self.rc,
            self.cbox,
            self.n,
            self.chunks,
            self.per_chunk,
        );
        let (t_ref, i_ref) = (self.t_ref, self.i_ref);
        let mut cp = *next;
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
                eq_e = eq_e.add(&self.energy(a, i).scaled(-l.e_ref / l.e_cp_ref));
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
        *next = cp;
    }

    /// The longest race of the charge box, if it has one.
    pub(super) fn race_time_cap(&self, cb: &mut ConicBuilder) {
        let (l, cbox, n, attacks, t_ref) =
            (&self.layout, self.cbox, self.n, self.attacks, self.t_ref);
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
    }
}
