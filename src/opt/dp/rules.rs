//! The dynamic programme with the scenario's shift rules (docs/dp.md).
//!
//! The simulator's rules: a shift cuts the drive for `pause_s` (the shift's duration), the next
//! shift may come `min_interval_s` after the last one began, and a shift moves at most
//! `max_step_gears` gears (one, unless the scenario allows gear jumps).
//!
//! **State** at a stage's start: the speed (grid), the gear, and the time since the last shift
//! began, `τ`, on a grid from `pause_s` to `min_interval_s` (the last point stands for every
//! `τ ≥ min_interval_s`: free to shift). `τ < pause_s` never occurs at a stage's start, because
//! a shift is one macro transition that covers its whole pause.
//!
//! **Controls** in gear g: coasting or a demand level in g (the free DP's transition,
//! `Problem::step_at` in `solve.rs`), `τ` advancing by the stage's time; and, when free to
//! shift, a shift to any gear within `max_step_gears`: the car coasts `pause_s` in the
//! simulator's steps (the automatic brake acting above the envelope), reaching some point inside
//! a later stage; from there to that stage's end it coasts or drives at full demand in the new
//! gear, the forces held. The value there is read at `τ = pause_s +` the time of that piece.
//!
//! The cost-to-go is interpolated bilinearly in speed and `τ`; the forward pass re-optimises at
//! the actual speed, gear and `τ` as the free DP does, and the battery is iterated the same way.

use rayon::prelude::*;

use super::drive::{DriveRow, DriveStamp, GridSteps};
use super::solve::{Control, DpSolution, Problem, Step, Tally};
use super::{DpError, DpSettings};
use crate::model::battery::PackState;
use crate::model::track::{Track, TrackPoint};
use crate::model::{Car, ShiftTiming};

/// The shift rules the programme obeys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftRules {
    /// Time without drive from a shift's start, s.
    pub pause_s: f64,
    /// Shortest time between two shifts' starts, s.
    pub min_interval_s: f64,
    /// Most gears one shift moves (1: one gear at a time).
    pub max_step_gears: usize,
    /// Grid step of the time since the last shift, s.
    pub tau_step_s: f64,
}

impl ShiftRules {
    /// The scenario's timing and gear jumps, a 0.1 s grid for the time since a shift.
    pub fn from_timing(t: &ShiftTiming) -> Self {
        Self {
            pause_s: t.duration_s,
            min_interval_s: t.min_interval_s,
            max_step_gears: t.max_gears_per_shift.max(1),
            tau_step_s: 0.1,
        }
    }
}

/// A shift of the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpShift {
    /// Distance where it begins, m.
    pub distance_m: f64,
    /// Time where it begins, s.
    pub time_s: f64,
    /// Speed where it begins, m/s.
    pub speed_mps: f64,
    /// Gear before, 0-based.
    pub from: usize,
    /// Gear after, 0-based.
    pub to: usize,
}

/// The solution with the shift rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RulesSolution {
    /// The stages as driven: `gear` is the gear engaged (`Some` throughout, demand 0 while
    /// coasting); a shift is one stage from the shift's start to the end of the stage in which
    /// its pause ends, with the gear after, and the demand and current of the piece after the
    /// pause.
    pub solution: DpSolution,
    /// The shifts in order.
    pub shifts: Vec<DpShift>,
    /// Gear at the start, 0-based.
    pub start_gear: usize,
}

/// The time-since-shift grid: points `pause + m Δ`, `m = 0..=last`; `last` is "free".
#[derive(Debug, Clone, Copy)]
struct TauGrid {
    pause_s: f64,
    interval_s: f64,
    step_s: f64,
    last: usize,
}

impl TauGrid {
    fn new(r: &ShiftRules) -> Self {
        let span = (r.min_interval_s - r.pause_s).max(0.0);
        let last = (span / r.tau_step_s).ceil() as usize;
        Self {
            pause_s: r.pause_s,
            interval_s: r.min_interval_s,
            step_s: if last > 0 { span / last as f64 } else { 1.0 },
            last,
        }
    }

    /// The point below `tau` and the weight of the one above.
    #[inline]
    fn locate(&self, tau: f64) -> (usize, f64) {
        if self.last == 0 || tau >= self.interval_s {
            return (self.last, 0.0);
        }
        let x = ((tau - self.pause_s) / self.step_s).max(0.0);
        let m = (x as usize).min(self.last - 1);
        (m, (x - m as f64).min(1.0))
    }
}

#[inline]
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    if t == 0.0 {
        a
    } else if a.is_infinite() || b.is_infinite() {
        f64::INFINITY
    } else {
        a + t * (b - a)
    }
}

/// Where a shift's pause ends.
#[derive(Debug, Clone, Copy)]
struct Pause {
    x: f64,
    v: f64,
    t: f64,
    /// The node at or after `x` (after the shift's node).
    node: usize,
    road: TrackPoint,
    /// Coasting from `x` to `node` (with the automatic brake above the envelope), if the pause
    /// ends before the node and the car does not stop.
    coast: Option<Step>,
}

/// A shift's macro transition.
#[derive(Debug, Clone, Copy)]
struct Macro {
    cost: f64,
    /// Node where it ends.
    node: usize,
    v1: f64,
    tau1: f64,
    time_s: f64,
    /// The piece after the pause (demand, step), if any.
    piece: Option<(f64, Step)>,
}

/// Per-thread work space of the backward pass.
struct Scratch {
    shifts: Vec<f64>,
    steps: Vec<Step>,
    best: Vec<f64>,
    profile: Vec<f64>,
}

struct Rules<'p, 'a> {
    p: &'p Problem<'a>,
    r: ShiftRules,
    tau: TauGrid,
    gears: usize,
    levels: usize,
    /// Values per node: `len × gears × (tau.last + 1)`.
    stride: usize,
}

impl Rules<'_, '_> {
    #[inline]
    fn idx(&self, j: usize, g: usize, m: usize) -> usize {
        (j * self.gears + g) * (self.tau.last + 1) + m
    }

    /// The cost-to-go in `row` (one node) at gear `g`, speed `v`, time since shift `tau`.
    #[inline]
    fn value(&self, row: &[f32], g: usize, v: f64, tau: f64) -> f64 {
        let grid = &self.p.grid;
        let x = (v / grid.step_mps).max(0.0);
        let j = (x as usize).min(grid.len - 2);
        let t = (x - j as f64).min(1.0);
        let (m, w) = self.tau.locate(tau);
        let at = |j: usize| {
            let a = row[self.idx(j, g, m)] as f64;
            if w == 0.0 {
                a
            } else {
                lerp(a, row[self.idx(j, g, m + 1)] as f64, w)
            }
        };
        let a = at(j);
        if t == 0.0 { a } else { lerp(a, at(j + 1), t) }
    }

    /// The node at or after distance `x`.
    fn node_at_or_after(&self, x: f64) -> usize {
        let nodes = &self.p.nodes;
        let n = nodes.len() - 1;
        let h = nodes[n] / n as f64;
        let mut k = ((x / h).floor() as usize).min(n);
        while k < n && nodes[k] < x - 1e-9 {
            k += 1;
        }
        k
    }

    /// The pause of a shift begun at node `k` from speed `v` with the pack at `pack`: coasting
    /// `pause_s` in the simulator's steps, and the coasting piece after it to the node (the same
    /// for every gear shifted into). `None` if the car stops in the pause.
    fn pause(&self, k: usize, v: f64, pack: &PackState) -> Option<Pause> {
        let p = self.p;
        let n = p.nodes.len() - 1;
        let lap = p.nodes[n];
        let (x, v, t) = p.coast_for(p.nodes[k], lap, v, self.r.pause_s)?;
        let node = self.node_at_or_after(x).max(k + 1);
        let road = p.track.at(x);
        let coast = if x >= p.nodes[n] - 1e-9 || p.nodes[node] - x <= 1e-9 {
            None
        } else if v > road.speed_limit_mps {
            p.brake_over(x, p.nodes[node], v, pack)
        } else {
            let c = Control {
                gear: None,
                demand_a: 0.0,
            };
            p.step_on(&road, p.nodes[node] - x, pack, v, c, f64::INFINITY)
        };
        Some(Pause {
            x,
            v,
            t,
            node,
            road,
            coast,
        })
    }

    /// The shift into gear `to` after the pause `ps` (begun at node `k`), against the values
    /// `rows` (node `base` first).
    fn shift(
        &self,
        ps: &Pause,
        pack: &PackState,
        to: usize,
        rows: &[f32],
        base: usize,
        cap_a: f64,
    ) -> Option<Macro> {
        let p = self.p;
        let n = p.nodes.len() - 1;
        let pause = self.r.pause_s;
        let (x, vp, tp, node) = (ps.x, ps.v, ps.t, ps.node);
        if x >= p.nodes[n] - 1e-9 {
            return Some(Macro {
                cost: tp,
                node: n,
                v1: vp,
                tau1: pause,
                time_s: tp,
                piece: None,
            });
        }
        let row = &rows[(node - base) * self.stride..][..self.stride];
        let rest = p.nodes[node] - x;
        if rest <= 1e-9 {
            return Some(Macro {
                cost: tp + self.value(row, to, vp, pause),
                node,
                v1: vp,
                tau1: pause,
                time_s: tp,
                piece: None,
            });
        }
        let finish = |demand: f64, s: Step| {
            let tau1 = pause + s.dt;
            Macro {
                cost: tp + p.cost(&s) + self.value(row, to, s.v1, tau1),
                node,
                v1: s.v1,
                tau1,
                time_s: tp + s.dt,
                piece: Some((demand, s)),
            }
        };
        let coast = ps.coast.map(|s| finish(0.0, s));
        if vp > ps.road.speed_limit_mps {
            // Above the envelope: coasting with the automatic brake, no drive.
            return coast;
        }
        let full = Control {
            gear: Some(to),
            demand_a: p.car.controller.motor_current_rating_a,
        };
        let drive = p
            .step_on(&ps.road, rest, pack, vp, full, cap_a)
            .map(|s| finish(full.demand_a, s));
        // Coasting first: it wins a tie.
        [coast, drive]
            .into_iter()
            .flatten()
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
    }

    /// Gears a shift from `g` may reach.
    fn targets(&self, g: usize) -> std::ops::RangeInclusive<usize> {
        g.saturating_sub(self.r.max_step_gears)..=(g + self.r.max_step_gears).min(self.gears - 1)
    }

    /// The controls in gear `g`: coasting, then its levels (indices into `p.controls`).
    fn in_gear(&self, g: usize) -> impl Iterator<Item = usize> {
        std::iter::once(0).chain(1 + g * self.levels..1 + (g + 1) * self.levels)
    }

    /// Values at node `k` for every gear and τ at speed point `j` into `out`, the drives of
    /// stamp `stamp` in `drive`; `mins` holds the next node's least value over τ by speed point
    /// and gear.
    #[allow(clippy::too_many_arguments)]
    fn node_values(
        &self,
        k: usize,
        pack: &PackState,
        j: usize,
        rows: &[f32],
        out: &mut [f32],
        scratch: &mut Scratch,
        (stamp, drive): (u32, &mut DriveRow),
        mins: &[f32],
    ) {
        let p = self.p;
        let v = p.grid.speed_mps(j);
        let next = &rows[..self.stride];
        let per_g = self.tau.last + 1;
        scratch.shifts.clear();
        let ps = self.pause(k, v, pack);
        scratch.shifts.extend((0..self.gears).map(|to| {
            ps.as_ref()
                .and_then(|ps| self.shift(ps, pack, to, rows, k + 1, p.stage_cap_a[k]))
                .map_or(f64::INFINITY, |m| m.cost)
        }));
        out.fill(f32::INFINITY);
        let mut steps = GridSteps::new(p, k, pack, v, stamp, drive);
        let coast = steps.step(p, 0);
        let grid = &p.grid;
        for g in 0..self.gears {
            let best = &mut scratch.best[..per_g];
            best.fill(f64::INFINITY);
            // A shift (from the last point, free to shift), first: the values are minima, and
            // the order in which their candidates come does not change them.
            let free = self.tau.last;
            for to in self.targets(g).filter(|&to| to != g) {
                if scratch.shifts[to] < best[free] {
                    best[free] = scratch.shifts[to];
                }
            }
            // The steps in g: coasting, then the levels up to the first the controller limits.
            let gear_steps = &mut scratch.steps;
            gear_steps.clear();
            let mut before: Option<Step> = None;
            for c in self.in_gear(g) {
                let st = if c == 0 {
                    coast.map(|s| (s, false))
                } else {
                    steps.step_limited(p, c)
                };
                let Some((st, limited)) = st else { continue };
                // A level whose step equals the level below's is limited by the controller, and
                // so is every level above it: they all give this step (`Controller::deliver`).
                if c > 1 + g * self.levels && before == Some(st) {
                    break;
                }
                before = (c > 0).then_some(st);
                gear_steps.push(st);
                // The controller says so: the next level would give this step and stop here.
                if limited {
                    break;
                }
            }
            // Their values, the highest level first (the one that wins most often), so that
            // `worst` is low early: a step whose stage cost plus the least value of the next
            // node's two speed points (any τ) is above the worst of `best` improves no τ point
            // and is skipped. An interpolation of finite values lies at or above the lesser
            // within a few rounding errors of the values (times of at most a race), which the
            // margin of 1e-9 (relative) covers many times over; infinite ones give infinity.
            let mut worst = best.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            for st in gear_steps.iter().rev() {
                let stage = p.cost(st);
                // The next node's values at v₁ for every τ, then interpolated in τ.
                let x = (st.v1 / grid.step_mps).max(0.0);
                let j1 = (x as usize).min(grid.len - 2);
                let floor =
                    f64::from(mins[j1 * self.gears + g].min(mins[(j1 + 1) * self.gears + g]));
                if stage + floor > worst + 1e-9 * (1.0 + worst.abs() + stage.abs()) {
                    continue;
                }
                let tv = (x - j1 as f64).min(1.0);
                let lo = &next[self.idx(j1, g, 0)..][..per_g];
                let hi = &next[self.idx(j1 + 1, g, 0)..][..per_g];
                // `τ_m + Δt` lies `Δt / step` points above `τ_m`: on the uniform grid the same
                // whole and fractional part for every m (one floor per control, not per τ);
                // from the interval on the car is free (the last point), as `TauGrid::locate`.
                let last = self.tau.last;
                // (`x ≥ 0` here and above: the casts truncate to the floor without libm's call.)
                let q = st.dt / self.tau.step_s;
                let up = q as usize;
                let w = q - up as f64;
                // Only the points `up..=last` are read below.
                let prof = &mut scratch.profile[..per_g];
                for m in up.min(last)..per_g {
                    prof[m] = lerp(lo[m] as f64, hi[m] as f64, tv);
                }
                for (m, b) in best.iter_mut().enumerate() {
                    let val = if m == last || m + up >= last {
                        prof[last]
                    } else if w == 0.0 {
                        prof[m + up]
                    } else {
                        lerp(prof[m + up], prof[m + up + 1], w)
                    };
                    let cost = stage + val;
                    if cost < *b {
                        *b = cost;
                    }
                }
                worst = best.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
            for m in 0..per_g {
                out[g * per_g + m] = best[m] as f32;
            }
        }
    }

    /// Backward pass with the pack at `soc[k]` on stage k; the values by node.
    fn backward(&self, soc: &[f64]) -> Vec<f32> {
        let p = self.p;
        let n = p.nodes.len() - 1;
        let mut all = vec![0.0f32; (n + 1) * self.stride];
        let per_j = self.gears * (self.tau.last + 1);
        let mut drives = vec![DriveRow::new(p.controls.len()); p.grid.len];
        let mut stamps = DriveStamp::default();
        let mut mins = vec![0.0f32; p.grid.len * self.gears];
        for k in (0..n).rev() {
            let (head, tail) = all.split_at_mut((k + 1) * self.stride);
            let row = &mut head[k * self.stride..];
            let pack = p.car.battery.pack_at(soc[k]);
            let per_g = self.tau.last + 1;
            let stamp = stamps.of(soc[k], p.stage_cap_a[k]);
            // The next node's least value over τ at each speed point and gear.
            for (m, vals) in mins.iter_mut().zip(tail[..self.stride].chunks_exact(per_g)) {
                *m = vals.iter().copied().fold(f32::INFINITY, f32::min);
            }
            row.par_chunks_mut(per_j)
                .zip(drives.par_iter_mut())
                .enumerate()
                .for_each_init(
                    || Scratch {
                        shifts: Vec::with_capacity(self.gears),
                        steps: Vec::with_capacity(1 + self.levels),
                        best: vec![0.0; per_g],
                        profile: vec![0.0; per_g],
                    },
                    |scratch, (j, (out, drive))| {
                        self.node_values(k, &pack, j, tail, out, scratch, (stamp, drive), &mins);
                    },
                );
        }
        all
    }

    /// Forward pass from the start against the values `all`.
    fn forward(&self, s: &DpSettings, all: &[f32]) -> Result<RulesSolution, DpError> {
        let p = self.p;
        let n = p.nodes.len() - 1;
        let per_c = p.lane.soc_per_coulomb;
        let (mut v, mut soc) = (s.start_speed_mps, s.soc_start);
        let mut sum = Tally::default();
        let (mut br, mut hottest) = (s.breaker_start, 0.0f64);
        let row = |k: usize| &all[k * self.stride..(k + 1) * self.stride];
        let start_gear = (0..self.gears)
            .min_by(|&a, &b| {
                self.value(row(0), a, v, f64::INFINITY)
                    .total_cmp(&self.value(row(0), b, v, f64::INFINITY))
            })
            .unwrap_or(0);
        let (mut g, mut tau) = (start_gear, f64::INFINITY);
        let mut stages = Vec::with_capacity(n);
        let mut shifts = Vec::new();
        let mut k = 0;
        while k < n {
            if soc <= 0.0 {
                return Err(DpError::Infeasible);
            }
            let pack = p.car.battery.pack_at(soc);
            let next = row(k + 1);
            let cap = p.limiter_cap_a(k, &br, v);
            let mut best: Option<(f64, usize, Step)> = None;
            for c in self.in_gear(g) {
                if let Some(st) = p.step_at(k, &pack, v, p.controls[c], cap) {
                    let cost = p.cost(&st) + self.value(next, g, st.v1, tau + st.dt);
                    if cost < best.map_or(f64::INFINITY, |b| b.0) {
                        best = Some((cost, c, st));
                    }
                }
            }
            let mut shift: Option<(usize, Macro)> = None;
            let ps = (tau >= self.r.min_interval_s)
                .then(|| self.pause(k, v, &pack))
                .flatten();
            if let Some(ps) = ps {
                for to in self.targets(g).filter(|&to| to != g) {
                    if let Some(m) = self.shift(&ps, &pack, to, all, 0, cap) {
                        let bar = shift.map_or(best.map_or(f64::INFINITY, |b| b.0), |s| s.1.cost);
                        if m.cost < bar {
                            shift = Some((to, m));
                        }
                    }
                }
            }
            if let Some((to, m)) = shift {
                if !m.cost.is_finite() {
                    return Err(DpError::Infeasible);
                }
                let (demand, i_b, v_b) = m
                    .piece
                    .map_or((0.0, 0.0, pack.ocv_v), |(d, st)| (d, st.i_b, st.v_b));
                stages.push(p.record((k, m.node), v, soc, &sum, Some(to), demand, (i_b, v_b, cap)));
                shifts.push(DpShift {
                    distance_m: p.nodes[k],
                    time_s: sum.time_s,
                    speed_mps: v,
                    from: g,
                    to,
                });
                // The pause draws nothing; the piece after it what it draws.
                let piece_dt = m.piece.map_or(0.0, |(_, st)| st.dt);
                sum.time_s += m.time_s - piece_dt;
                soc -= sum.add(piece_dt, i_b, v_b) * per_c;
                self.p.heat(&mut br, 0.0, m.time_s - piece_dt);
                hottest = hottest.max(self.p.heat(&mut br, i_b, piece_dt));
                (v, g, tau, k) = (m.v1, to, m.tau1, m.node);
                continue;
            }
            let (cost, c, st) = best.ok_or(DpError::Infeasible)?;
            if !cost.is_finite() {
                return Err(DpError::Infeasible);
            }
            stages.push(p.record(
                (k, k + 1),
                v,
                soc,
                &sum,
                Some(g),
                p.controls[c].demand_a,
                (st.i_b, st.v_b, cap),
            ));
            soc -= sum.add(st.dt, st.i_b, st.v_b) * per_c;
            hottest = hottest.max(p.heat(&mut br, st.i_b, st.dt));
            (v, tau, k) = (st.v1, tau + st.dt, k + 1);
        }
        Ok(RulesSolution {
            solution: DpSolution {
                time_s: sum.time_s,
                charge_c: sum.charge_c,
                energy_j: sum.energy_j,
                current_sq_a2s: sum.current_sq_a2s,
                final_soc: soc,
                final_breaker: br,
                max_breaker_heat: hottest,
                stages,
                iteration_times_s: Vec::new(),
                grid_points: p.grid.len,
                controls: p.controls.len() + self.gears - 1,
            },
            shifts,
            start_gear,
        })
    }
}

/// Solves one attack of `car` on `track` under the shift rules `r`: the backward pass at the
/// start SOC, then passes with the SOC of the previous solution until the lap time moves by less
/// than 1 ms (or `max_iterations`). The start gear is the best one (a standing start takes the
/// first).
pub fn solve_lap_with_rules(
    car: &Car,
    track: &Track,
    s: &DpSettings,
    r: &ShiftRules,
) -> Result<RulesSolution, DpError> {
    let ok = |x: f64| x.is_finite() && x >= 0.0;
    if !(ok(r.pause_s) && ok(r.min_interval_s) && r.max_step_gears >= 1 && r.tau_step_s > 0.0) {
        return Err(DpError::Settings(
            "shift rules need a pause ≥ 0 s, an interval ≥ 0 s, a jump of ≥ 1 gear and a τ step > 0"
                .into(),
        ));
    }
    let mut p = Problem::new(car, track, s)?;
    let tau = TauGrid::new(r);
    let gears = car.gears.rpm_per_mps.len();
    let n = p.nodes.len() - 1;
    let mut soc = vec![s.soc_start; n];
    let mut caps = vec![s.cap_a; n];
    let mut times = Vec::new();
    let mut last: Option<RulesSolution> = None;
    for _ in 0..s.max_iterations.max(1) {
        p.stage_cap_a.clone_from(&caps);
        let rules = Rules {
            p: &p,
            r: *r,
            tau,
            gears,
            levels: s.levels,
            stride: p.grid.len * gears * (tau.last + 1),
        };
        let all = rules.backward(&soc);
        let sol = rules.forward(s, &all)?;
        times.push(sol.solution.time_s);
        let settled = last
            .as_ref()
            .is_some_and(|l| (l.solution.time_s - sol.solution.time_s).abs() < 1e-3);
        // The SOC and the cap at every node, from the stage that covers it.
        for st in &sol.solution.stages {
            let a = rules.node_at_or_after(st.distance_m);
            let b = rules.node_at_or_after(st.distance_m + st.length_m).min(n);
            soc[a..b].fill(st.soc);
            caps[a..b].fill(st.cap_a);
        }
        last = Some(sol);
        if settled {
            break;
        }
    }
    // The loop above runs at least once (its count is ≥ 1), and each pass sets `last`.
    let mut sol = last.expect("at least one iteration");
    sol.solution.iteration_times_s = times;
    Ok(sol)
}
