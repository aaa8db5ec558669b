//! The distance grid, the road on each segment, and the speed ceiling: an upper bound on the
//! speed the simulated car can have at each point of a lap, whatever the strategy.
//!
//! **The ceiling (R7).** Let `g(s, v)` be the largest acceleration the car can have at `(s, v)`:
//! the largest tractive force at that speed, minus drag, the road force and the brake force the
//! simulator's driver applies above the cornering envelope (`m min((v − v_env)/τ, a_brk)`). Every
//! term makes `g` non-increasing in `v`. The kernel holds each step's forces from the state at
//! its start, which lies at most `Δs = v dt` behind and at most `a⁺ dt` slower; so the
//! simulated speed obeys `dv/dt ≤ g̃(s, v) = max_{s' ∈ [s − Δs, s]} g(s', v − a⁺ dt)`, still
//! non-increasing in `v`. On a fine grid (≤ 0.5 m) the ceiling `β = V²` is advanced by
//! `β₁ = β₀ + 2 δ M` with `M` at least the largest `g̃` over the step at every `β` the line
//! passes through (`g̃(β₀)` when rising; the root of `M = g̃(β₀ + 2δM)` when falling). A
//! comparison argument (at a first crossing the simulated `v²`
//! would equal the ceiling, where its slope is at most `2 g̃ ≤ 2M`) shows `v(s)² ≤ β(s)` with `β`
//! linear between fine points. Each segment gets from it a cap on `v²` at its nodes and on the
//! mean of `v²` over the segment.
//!
//! **The road (exact, with the kernel's lag).** The elevation is piecewise linear, so on every
//! segment `∫ m g sin θ ds = m g Δz` and `∫ C_rr m g cos θ ds` are exact sums over the profile's
//! pieces. The kernel holds the grade of the step's start, up to `Δs` behind: the road work it
//! charges is at least `∫ min_{s' ∈ [s − Δs, s]} F_road(s') ds`, which is what the bound uses.

use super::limits::RelaxedCar;
use super::{BoundSettings, BoundStart};
use crate::model::track::Track;

/// One segment `[s_i, s_{i+1}]` of the grid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Segment {
    /// Lower bound on the road work (rolling + grade) the simulator charges here, J.
    pub road_work_j: f64,
    /// Largest mean of `v²` over the segment the ceiling allows, m²/s².
    pub mean_speed2_max: f64,
    /// Largest speed in the segment and the lag window behind it, m/s.
    pub speed_max_mps: f64,
    /// Largest rate of increase of `v²` with distance, m/s² (`2 a_max`).
    pub rise_rate_mps2: f64,
    /// Largest rate of decrease of `v²` with distance, m/s² (`2 d_max`).
    pub fall_rate_mps2: f64,
    /// Largest force that can push the car forward without the motor (downhill, tail wind), N.
    pub push_n: f64,
}

/// The grid of one lap (all attacks share it).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Grid {
    /// Segment length, m.
    pub step_m: f64,
    /// Node positions, m (N + 1, from 0 to the lap length).
    pub nodes_m: Vec<f64>,
    /// Ceiling on `v²` at the nodes, m²/s².
    pub node_speed2_max: Vec<f64>,
    /// Segments (N).
    pub segments: Vec<Segment>,
    /// Largest distance a kernel step covers, m.
    pub lag_m: f64,
    /// Largest speed anywhere on the lap, m/s.
    pub speed_max_mps: f64,
    /// First position after the start where the ceiling is zero (the car cannot get past), m.
    pub stuck_at_m: Option<f64>,
    /// Spacing of the fine points of the ceiling, m.
    pub ceiling_step_m: f64,
    /// Ceiling on `v²` at the fine points, m²/s² (linear in between).
    pub ceiling_speed2: Vec<f64>,
}

/// The road forces of the track's pieces, for interval queries.
struct Road<'a> {
    track: &'a Track,
    /// Piece boundaries (the profile nodes, closing node included).
    nodes: &'a [f64],
    /// `F_road` per piece, N.
    force_n: Vec<f64>,
    /// Cornering envelope nodes `(s, v)` if the simulator brakes for one.
    envelope: Option<(&'a [f64], &'a [f64])>,
}

impl<'a> Road<'a> {
    fn new(track: &'a Track, rc: &RelaxedCar) -> Self {
        let nodes = track.nodes_m();
        let force_n = nodes
            .windows(2)
            .map(|w| rc.road_n(track.at(0.5 * (w[0] + w[1])).sin_grade))
            .collect();
        let envelope = track
            .corner_limit
            .as_ref()
            .map(|c| (c.envelope_mps.axis().points(), c.envelope_mps.values()));
        Self {
            track,
            nodes,
            force_n,
            envelope,
        }
    }

    /// Index of the piece containing `s` (the later one at a node).
    fn piece(&self, s: f64) -> usize {
        let i = self.nodes.partition_point(|&p| p <= s);
        i.saturating_sub(1).min(self.force_n.len() - 1)
    }

    /// Smallest and largest road force over `[lo, hi]`, N.
    fn force_range(&self, lo: f64, hi: f64) -> (f64, f64) {
        let (a, b) = (self.piece(lo), self.piece(hi));
        self.force_n[a..=b]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(mn, mx), &f| {
                (mn.min(f), mx.max(f))
            })
    }

    /// Largest and smallest cornering envelope over `[lo, hi]`, m/s (infinite without one).
    fn envelope_range(&self, lo: f64, hi: f64) -> (f64, f64) {
        match self.envelope {
            None => (f64::INFINITY, f64::INFINITY),
            Some((xs, _)) => {
                let mut mx = self
                    .track
                    .speed_envelope_mps(lo)
                    .max(self.track.speed_envelope_mps(hi));
                let mut mn = self
                    .track
                    .speed_envelope_mps(lo)
                    .min(self.track.speed_envelope_mps(hi));
                let start = xs.partition_point(|&p| p <= lo);
                for &x in xs[start..].iter().take_while(|&&p| p < hi) {
                    let v = self.track.speed_envelope_mps(x);
                    mx = mx.max(v);
                    mn = mn.min(v);
                }
                (mx, mn)
            }
        }
    }

    /// `∫_{x0}^{x1} min_{s' ∈ [max(0, s − lag), s]} F_road(s') ds`, J.
    fn lagged_work_j(&self, x0: f64, x1: f64, lag: f64) -> f64 {
        let mut cuts = vec![x0, x1];
        let first = self.nodes.partition_point(|&p| p < x0 - lag);
        for &p in self.nodes[first..].iter().take_while(|&&p| p < x1) {
            for c in [p, p + lag] {
                if c > x0 && c < x1 {
                    cuts.push(c);
                }
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.windows(2)
            .map(|w| {
                let mid = 0.5 * (w[0] + w[1]);
                let (mn, _) = self.force_range((mid - lag).max(0.0), mid);
                mn * (w[1] - w[0])
            })
            .sum()
    }
}

impl Grid {
    /// Discretises `track` for the relaxed car and computes the speed ceiling.
    pub fn new(track: &Track, rc: &RelaxedCar, settings: &BoundSettings) -> Self {
        let n = (track.length_m / settings.grid_step_m).ceil().max(1.0) as usize;
        let h = track.length_m / n as f64;
        let nodes_m: Vec<f64> = (0..=n).map(|i| i as f64 * h).collect();
        let road = Road::new(track, rc);
        let sub = (h / 0.5).ceil().max(1.0) as usize;
        let force = |_: f64, v: f64| rc.max_tractive_force_at_n(v);
        let (beta, stuck_at_m) = ceiling_with(track, rc, settings, h / sub as f64, n * sub, &force);
        let speed_max_mps = beta.iter().copied().fold(0.0, f64::max).sqrt();
        let dt = settings.sim_dt_s;
        let lag_m = dt * speed_max_mps;
        let m_eff = rc.effective_mass_kg;
        let aero_push = (-rc.aero_n(0.0)).max(0.0);

        let segments = (0..n)
            .map(|i| {
                let (x0, x1) = (nodes_m[i], nodes_m[i + 1]);
                let lo_glob = (x0 - lag_m).max(0.0);
                let k_lo = ((lo_glob / (h / sub as f64)).floor() as usize).min(i * sub);
                let mean = beta[i * sub..=(i + 1) * sub]
                    .windows(2)
                    .map(|w| 0.5 * (w[0] + w[1]))
                    .sum::<f64>()
                    / sub as f64;
                let vmax = beta[k_lo..=(i + 1) * sub]
                    .iter()
                    .copied()
                    .fold(0.0, f64::max)
                    .sqrt();
                // A step ending in the segment started at most dt · vmax behind.
                let lag = dt * vmax;
                let lo = (x0 - lag).max(0.0);
                let (f_min, f_max) = road.force_range(lo, x1);
                let (_, env_min) = road.envelope_range(lo, x1);
                let brake_n = if road.envelope.is_some() && vmax > env_min {
                    rc.mass_kg * rc.brake_decel_mps2
                } else {
                    0.0
                };
                let push_n = (-f_min).max(0.0) + aero_push;
                Segment {
                    road_work_j: road.lagged_work_j(x0, x1, lag),
                    mean_speed2_max: mean,
                    speed_max_mps: vmax,
                    rise_rate_mps2: 2.0 * (rc.max_tractive_force_n + aero_push - f_min) / m_eff,
                    fall_rate_mps2: 2.0 * (rc.aero_n(vmax) + f_max + brake_n) / m_eff,
                    push_n,
                }
            })
            .collect();
        Grid {
            step_m: h,
            node_speed2_max: (0..=n).map(|i| beta[i * sub]).collect(),
            nodes_m,
            segments,
            lag_m,
            speed_max_mps,
            stuck_at_m,
            ceiling_step_m: h / sub as f64,
            ceiling_speed2: beta,
        }
    }

    /// The speed ceiling at `distance_m` from the line, m/s: no strategy is faster there.
    pub fn speed_ceiling_mps(&self, distance_m: f64) -> f64 {
        let last = self.ceiling_speed2.len() - 1;
        let x = (distance_m / self.ceiling_step_m).clamp(0.0, last as f64);
        let k = (x.floor() as usize).min(last.saturating_sub(1));
        let t = x - k as f64;
        let b = &self.ceiling_speed2;
        (b[k] + t * (b[(k + 1).min(last)] - b[k])).max(0.0).sqrt()
    }
}

/// The ceiling `β = V²` of a lap of `track` on `k_max + 1` fine points spaced `delta` m, and the
/// first point where the car is stuck (see the module docs), with the tractive-force limit
/// `force(x, v)` (N; at least the force any step starting at or after position `x` at speed `v`
/// can have, non-increasing in `v` and never above `rc.max_tractive_force_n`). The convex grid
/// passes the relaxed car's; the battery-aware bound ([`crate::opt::dp::bound`]) one that knows
/// the SOC by position.
pub(crate) fn ceiling_with(
    track: &Track,
    rc: &RelaxedCar,
    settings: &BoundSettings,
    delta: f64,
    k_max: usize,
    force: &dyn Fn(f64, f64) -> f64,
) -> (Vec<f64>, Option<f64>) {
    let road = Road::new(track, rc);
    let dt = settings.sim_dt_s;
    let m_eff = rc.effective_mass_kg;
    let (push_min, _) = road.force_range(0.0, road.track.length_m);
    let aero_push = (-rc.aero_n(0.0)).max(0.0);
    let a_up = (rc.max_tractive_force_n + aero_push + (-push_min).max(0.0)) / m_eff;
    let use_env = settings.cornering && road.envelope.is_some();
    // Largest acceleration over positions [lo, hi] for a car whose speed now is `v`. The step
    // started at most `a⁺ dt` slower, with `a⁺ ≤ (F_t,max(v_n) + push)/m_eff` and
    // `v_n ≥ v − a_up dt`; every force is evaluated at that slowest step-start speed.
    let accel = |lo: f64, hi: f64, v: f64| {
        let (f_min, _) = road.force_range(lo, hi);
        let push = (-f_min).max(0.0) + aero_push;
        let a1 = (force(lo, (v - a_up * dt).max(0.0)) + push) / m_eff;
        let vn = (v - a1 * dt).max(0.0);
        let brake = if use_env {
            let (env_max, _) = road.envelope_range(lo, hi);
            if vn > env_max {
                rc.mass_kg * ((vn - env_max) / rc.brake_response_s).min(rc.brake_decel_mps2)
            } else {
                0.0
            }
        } else {
            0.0
        };
        (force(lo, vn) - rc.aero_n(vn) - f_min - brake) / m_eff
    };
    let v0 = match settings.start {
        BoundStart::Standing => 0.0,
        BoundStart::Flying { speed_mps } => speed_mps,
    };
    let mut beta = Vec::with_capacity(k_max + 1);
    beta.push(v0 * v0);
    let mut stuck = None;
    for k in 0..k_max {
        let (x0, x1) = (k as f64 * delta, (k + 1) as f64 * delta);
        let b0 = beta[k];
        // The lag window behind the step: grow it until it covers a step at the fastest speed
        // the ceiling allows in it.
        let mut lag = dt * b0.sqrt();
        let mut m0;
        loop {
            let lo = (x0 - lag).max(0.0);
            m0 = accel(lo, x1, b0.sqrt());
            let b_hi = b0 + 2.0 * delta * m0.max(0.0);
            let back = ((lo / delta).floor() as usize).min(k);
            let v_hi = beta[back..=k].iter().copied().fold(b_hi, f64::max).sqrt();
            let want = dt * v_hi;
            if want <= lag * (1.0 + 1e-12) {
                break;
            }
            lag = want;
        }
        let lo = (x0 - lag).max(0.0);
        // The ceiling is the line of slope 2M through the step; it holds if M ≥ g̃ wherever the
        // line runs. Rising (g̃(β₀) ≥ 0): M = g̃(β₀). Falling: the tightest M < 0 is the root of
        // M = g̃(β₀ + 2δM) (g̃ is non-increasing in β), bracketed and rounded up by bisection —
        // this keeps the ceiling on a stiff attractor such as the brakes' response.
        let m = if m0 >= 0.0 {
            m0
        } else {
            let phi = |mm: f64| accel(lo, x1, (b0 + 2.0 * delta * mm).max(0.0).sqrt()) - mm;
            let (mut a, mut b) = (m0, 0.0);
            for _ in 0..60 {
                let mid = 0.5 * (a + b);
                if phi(mid) > 0.0 {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            b
        };
        let b1 = (b0 + 2.0 * delta * m).max(0.0);
        if b1 <= 0.0 && stuck.is_none() {
            stuck = Some(x1);
        }
        beta.push(b1);
    }
    (beta, stuck)
}
