//! The rows of one segment, family by family (R1–R5 of the bound's formulation).

use super::Rows;
use crate::opt::bound::conic::{Affine, ConicBuilder};
use crate::opt::bound::limits::BatteryLimits;
use crate::opt::bound::problem::var;

impl Rows<'_> {
    /// Segment `i` of attack `a`: work and kinetic energy, the speed cones and the tent of the
    /// rise and fall rates.
    pub(super) fn kinematics(&self, cb: &mut ConicBuilder, a: usize, i: usize) {
        let (l, rc, h, dt, v_ref, v2) =
            (&self.layout, self.rc, self.h, self.dt, self.v_ref, self.v2);
        let (m, m_eff, k_m, vw, tail, wind_const) = (
            self.m,
            self.m_eff,
            self.k_m,
            self.vw,
            self.tail,
            self.wind_const,
        );
        let sg = &self.grid.segments[i];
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
    }

    /// Segment `i` of attack `a`: the tractive force and the on and off times.
    pub(super) fn traction(&self, cb: &mut ConicBuilder, a: usize, i: usize) {
        let (l, rc, h, v_ref) = (&self.layout, self.rc, self.h, self.v_ref);
        let sg = &self.grid.segments[i];
        let col = |k| l.seg(a, i, k);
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
    }

    /// Segment `i` of attack `a`: the cut-off current lines (R5).
    pub(super) fn cutoff(&self, cb: &mut ConicBuilder, a: usize, i: usize, bat: &BatteryLimits) {
        let (l, h, t_ref, i_ref, chunks, per_chunk) = (
            &self.layout,
            self.h,
            self.t_ref,
            self.i_ref,
            self.chunks,
            self.per_chunk,
        );
        let chunk_cutoff = &self.chunk_cutoff;
        let sg = &self.grid.segments[i];
        let col = |k| l.seg(a, i, k);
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
    }

    /// Segment `i` of attack `a`: the split over the gears and each gear's force line (R4).
    pub(super) fn gears(&self, cb: &mut ConicBuilder, a: usize, i: usize, bat: &BatteryLimits) {
        let (l, rc, h, dt, v_ref, eta_c) = (
            &self.layout,
            self.rc,
            self.h,
            self.dt,
            self.v_ref,
            self.eta_c,
        );
        let (gears, beta_gear) = (&rc.gears, &self.beta_gear);
        let sg = &self.grid.segments[i];
        let col = |k| l.seg(a, i, k);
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
            let top_mps = (bat.ocv_v / gear.back_emf_v_per_mps + rise_mps).min(sg.speed_max_mps);
            let f_g = rc.max_motor_torque_nm * gear.force_per_nm * h / l.e_ref;
            // Force line: F ≤ f a ((V̂ − K_e (ω/v) v₀)/R_c − I₀), row scaled by A_g (none
            // without resistance: the top speed is then the whole limit).
            if circuit_ohm > 1e-9 {
                let fa = gear.force_per_nm * rc.torque_slope_nm_per_a;
                let b_g = fa * gear.back_emf_v_per_mps / circuit_ohm;
                let a_g = fa * (bat.ocv_v / circuit_ohm - rc.friction_current_a) + b_g * rise_mps;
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
    }

    /// Segment `i` of attack `a`: the duty-limit copper, the current cap, the charge and
    /// `∫I² dt`.
    pub(super) fn charge(&self, cb: &mut ConicBuilder, a: usize, i: usize, bat: &BatteryLimits) {
        let (l, rc, dt, t_ref, i_ref, copper_share) = (
            &self.layout,
            self.rc,
            self.dt,
            self.t_ref,
            self.i_ref,
            self.copper_share,
        );
        let sg = &self.grid.segments[i];
        let col = |k| l.seg(a, i, k);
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
            .add(
                &self
                    .energy(a, i)
                    .scaled(l.e_ref / (bat.ocv_v * i_ref * t_ref)),
            );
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
}
