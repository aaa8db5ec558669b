//! A lower bound on the race time that knows the battery (docs/dp_bound.md).
//!
//! **The ceiling at a SOC.** The convex bound's speed ceiling (R7, [`crate::opt::bound::grid`])
//! is a comparison argument: if `g(s, v)` bounds the acceleration of any simulated step from
//! above and is non-increasing in `v`, the line `β₁ = β₀ + 2δM` through the fine points stays
//! above every simulated `v²`. Here the tractive force in `g` is the model's own (the step
//! kernel's controller, motor map and gears at full demand, the best gear), for the most
//! favourable pack a race can have at that point: the largest OCV and least resistance at or
//! below an upper bound `σ(s)` on its SOC. Tabulated on a speed × SOC grid and rounded the safe
//! way in both (each cell takes the largest force of its samples, then the table is made
//! non-increasing in speed and non-decreasing in SOC, and a query reads the cell's slow,
//! high-SOC corner), so no grid rounding enters the state: the ceiling is integrated on its own
//! 0.5 m points as before. The time any race takes is at least `∫ ds / √β`.
//!
//! **The least charge consistent with a time.** `σ(s) = SOC₀ − Q(s)/C` needs a floor `Q(s)` on
//! the charge every race has drawn by `s`. A race of at most `T` seconds reaches `s` within
//! `τ(s) = T − R(s)`, `R(s)` the least time of the rest (the ceiling's). On each grid piece of
//! length `ℓᵢ` it spends `tᵢ ≥ ℓᵢ / v̄ᵢ^max` (the ceiling's time), and by Hölder its drag work is
//! at least `c ℓᵢ³ / tᵢ²`; the least total over `Σ tᵢ ≤ τ` is at `v̄ᵢ = min(v̄ᵢ^max, u)` (one
//! multiplier `u` for the time, found by bisection). With the road work (exact, lagged, from
//! the convex grid), less the kinetic energy at each attack's start and the kernel's lag on the
//! drag, the wheel work `W` is bounded below; the battery draws at least
//! `P_b ≥ b F v + (r/η_c) F²` (R3/R4 of the convex bound) and `∫ F² dt ≥ W² / ∫ v ds` by
//! Cauchy–Schwarz. That terminal energy `E` is at most the OCV envelope's integral over the
//! charge drawn, `Φ̂(Q)` (R5), less the resistive loss `R_min ∫ I² dt ≥ R_min Q² / τ`: so
//! `Q(s)` is at least the least `Q` with `Φ̂(Q) − R_min Q² / τ ≥ b W + (r/η_c) W² / ∫v ds`.
//!
//! **The time cap.** Every race of at most `T` seconds draws the floors, so it is at least
//! `B(T)` (the ceiling's time with them): `min(T, B(T))` is a bound, and the best is where the
//! two cross. A fixed number of bisection trials finds it; each trial runs `rounds` rounds, each
//! computing the floors with the previous round's ceiling (valid by induction: every race of at
//! most `T` lies under every round's ceiling).
//!
//! What the ceiling drops (a relaxation, so the bound stays below): the shift rules and pauses
//! (any gear at any time), the PID driver, the breaker's heat, the cut-off voltage, the rests.
//!
//! **With the heat.** [`floored_bound`] puts the floors of a cap into the convex program, which
//! knows the breaker's heat ([`ChargeFloors`], `ChargeBox::lower_c`): every race of at most `T`
//! seconds draws them, so it is a point of that program's box and takes at least its optimum;
//! `min(T, optimum)` is bisected as in [`crate::opt::bound::tighten`] (docs/dp_bound.md).

use std::time::Instant;

use crate::model::Car;
use crate::model::battery::PackState;
use crate::model::motor::RPM_TO_RAD_PER_S;
use crate::model::track::Track;
use crate::opt::bound::grid::{Grid, ceiling_with};
use crate::opt::bound::{BoundError, BoundSettings, BoundStart, RelaxedCar};

mod floors;
pub use floors::{ChargeFloors, Floors, LATER_GRID_M, floored_bound, later_bounds};

/// How the battery-aware bound is computed (what it bounds comes from [`BoundSettings`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BatteryBoundSettings {
    /// Distance between the charge-floor checkpoints, m.
    pub checkpoint_m: f64,
    /// Bisection trials on the time cap.
    pub trials: usize,
    /// Floor-and-ceiling rounds per trial.
    pub rounds: usize,
    /// Speed step of the force table, m/s.
    pub speed_step_mps: f64,
    /// SOC step of the force table.
    pub soc_step: f64,
    /// A bound already known, s (0: none). If the battery-aware bound cannot reach it (one trial
    /// decides: `B(T) − T` falls with `T`), the bisection stops there and reports its uncapped
    /// bound, flagged [`BatteryBound::below_known`].
    pub known_bound_s: f64,
}

impl Default for BatteryBoundSettings {
    /// Checkpoints every 50 m, 20 trials of 2 rounds, a 0.05 m/s × 0.0025 force table.
    fn default() -> Self {
        Self {
            checkpoint_m: 50.0,
            trials: 20,
            rounds: 2,
            speed_step_mps: 0.05,
            soc_step: 0.0025,
            known_bound_s: 0.0,
        }
    }
}

/// The battery-aware bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BatteryBound {
    /// The bound on the race time (all attacks), s.
    pub time_s: f64,
    /// The ceiling's time per attack at the crossing, s.
    pub attack_times_s: Vec<f64>,
    /// The ceiling's time with the SOC held at the start's (no floors), s.
    pub soc_held_s: f64,
    /// The ceiling's time with the floors of the road work alone (no time cap), s.
    pub uncapped_s: f64,
    /// Checkpoint positions in a lap, m.
    pub checkpoints_m: Vec<f64>,
    /// The charge floors at the crossing, per attack and checkpoint, C.
    pub floors_c: Vec<Vec<f64>>,
    /// The largest SOC any race within the bound's time can have at the finish.
    pub final_soc_max: f64,
    /// The ceiling at the grid's nodes at the crossing, per attack, m/s.
    pub node_speed_mps: Vec<Vec<f64>>,
    /// True when the bound could not reach [`BatteryBoundSettings::known_bound_s`] (it is then
    /// the uncapped bound, below its best).
    pub below_known: bool,
    /// Ceiling solves.
    pub solves: usize,
    /// Wall time, s.
    pub wall_s: f64,
}

/// The largest wheel force at full demand in the best gear, under the cap, for the most
/// favourable pack at or below a SOC: a table rounded the safe way (module docs).
struct ForceTable {
    dv: f64,
    dsoc: f64,
    nv: usize,
    ns: usize,
    force_n: Vec<f64>,
}

impl ForceTable {
    fn new(car: &Car, rc: &RelaxedCar, cap_a: f64, top_mps: f64, s: &BatteryBoundSettings) -> Self {
        let (dv, dsoc) = (s.speed_step_mps, s.soc_step);
        let nv = (top_mps / dv).ceil() as usize + 2;
        let ns = (rc.initial_soc / dsoc).ceil() as usize + 1;
        let exact = |pack: &PackState, v: f64| {
            let cap = car.controller.cap_for_voltage_a(pack, cap_a);
            // The driver's demand never exceeds its largest current.
            let demand = car
                .controller
                .motor_current_rating_a
                .min(car.driver.max_current_a);
            (0..car.gears.rpm_per_mps.len())
                .map(|g| {
                    let rpm = v * car.gears.rpm_per_mps[g];
                    let e = car.controller.deliver(
                        &car.motor,
                        pack,
                        demand,
                        rpm * RPM_TO_RAD_PER_S,
                        cap,
                    );
                    let torque = if e.motor_current_a > 0.0 {
                        car.motor.torque_nm(e.motor_current_a, rpm).max(0.0)
                    } else {
                        0.0
                    };
                    torque * car.gears.force_per_nm[g]
                })
                .fold(0.0, f64::max)
        };
        let mut force_n = vec![0.0; ns * nv];
        for i in 0..ns {
            let soc = (i as f64 * dsoc).min(rc.initial_soc);
            let b = rc.battery_between(rc.soc_reserve, soc);
            let pack = PackState {
                ocv_v: b.ocv_v,
                resistance_ohm: b.resistance_ohm,
            };
            let row = &mut force_n[i * nv..(i + 1) * nv];
            for (j, f) in row.iter_mut().enumerate() {
                let v = j as f64 * dv;
                // The cell [v, v + dv]: its ends and three points inside.
                *f = (0..=4)
                    .map(|q| exact(&pack, v + 0.25 * q as f64 * dv))
                    .fold(0.0, f64::max);
            }
            // Non-increasing in speed: every later cell's force is allowed here too.
            for j in (0..nv - 1).rev() {
                row[j] = row[j].max(row[j + 1]);
            }
            for (j, f) in row.iter_mut().enumerate() {
                *f = f.min(rc.max_tractive_force_at_n(j as f64 * dv));
            }
        }
        // Non-decreasing in SOC.
        for i in 1..ns {
            for j in 0..nv {
                let lower = force_n[(i - 1) * nv + j];
                let f = &mut force_n[i * nv + j];
                *f = f.max(lower);
            }
        }
        Self {
            dv,
            dsoc,
            nv,
            ns,
            force_n,
        }
    }

    /// The force at speed `v` for a pack at SOC at most `soc`: the cell's slow, high-SOC corner.
    fn at(&self, v: f64, soc: f64) -> f64 {
        let j = ((v.max(0.0) / self.dv).floor() as usize).min(self.nv - 1);
        let i = ((soc.max(0.0) / self.dsoc).ceil() as usize).min(self.ns - 1);
        self.force_n[i * self.nv + j]
    }
}

/// A lap's ceiling: `β` on the fine points, its time per grid piece and its largest speed there.
#[derive(Clone)]
struct Ceiling {
    beta: Vec<f64>,
    piece_time_s: Vec<f64>,
    piece_vmax_mps: Vec<f64>,
    time_s: f64,
}

/// The SOC-held ceiling, the floors without a time cap and the ceilings with them.
type Uncapped = (Ceiling, Vec<Vec<f64>>, Vec<Ceiling>);

/// Everything fixed across trials.
struct Setup<'a> {
    track: &'a Track,
    rc: RelaxedCar,
    settings: &'a BoundSettings,
    table: ForceTable,
    grid: Grid,
    delta: f64,
    sub: usize,
    /// Checkpoint node indices of a lap (node 0 first).
    checks: Vec<usize>,
    a_up: f64,
    start_ke_j: f64,
    /// Lower bounds on the time of the attacks after each attack, s (0: the ceilings' alone).
    later_s: Vec<f64>,
}

impl<'a> Setup<'a> {
    /// The relaxed car, the grid, the checkpoints and the force table of `car` on `track`.
    fn new(
        car: &Car,
        track: &'a Track,
        settings: &'a BoundSettings,
        s: &BatteryBoundSettings,
    ) -> Result<Self, BoundError> {
        if !(s.checkpoint_m > 0.0 && s.speed_step_mps > 0.0 && s.soc_step > 0.0 && s.rounds >= 1) {
            return Err(BoundError::Setting {
                field: "battery bound",
                message: "needs positive steps and at least one round".into(),
            });
        }
        let rc = RelaxedCar::new(car, settings)?;
        let grid = Grid::new(track, &rc, settings);
        let n = grid.segments.len();
        let sub = (grid.step_m / 0.5).ceil().max(1.0) as usize;
        let stride = ((s.checkpoint_m / grid.step_m).round() as usize).max(1);
        let checks: Vec<usize> = (0..n).step_by(stride).collect();
        let push = track
            .nodes_m()
            .windows(2)
            .map(|w| -rc.road_n(track.at(0.5 * (w[0] + w[1])).sin_grade))
            .fold(0.0, f64::max)
            + (-rc.aero_n(0.0)).max(0.0);
        let v0 = match settings.start {
            BoundStart::Standing => 0.0,
            BoundStart::Flying { speed_mps } => speed_mps,
        };
        let table = ForceTable::new(
            car,
            &rc,
            settings.battery_current_cap_a,
            grid.speed_max_mps + 1.0,
            s,
        );
        Ok(Setup {
            track,
            a_up: (rc.max_tractive_force_n + push) / rc.effective_mass_kg,
            start_ke_j: 0.5 * rc.effective_mass_kg * v0 * v0,
            later_s: vec![0.0; settings.attacks.max(1)],
            rc,
            settings,
            table,
            delta: grid.step_m / sub as f64,
            sub,
            checks,
            grid,
        })
    }
}

impl Setup<'_> {
    /// The ceiling of one attack whose SOC at lap position `x` is at most `soc_at(x)`.
    fn ceiling(&self, soc_at: &dyn Fn(f64) -> f64) -> Result<Ceiling, BoundError> {
        let n = self.grid.segments.len();
        let force = |x: f64, v: f64| self.table.at(v, soc_at(x));
        let (beta, stuck) = ceiling_with(
            self.track,
            &self.rc,
            self.settings,
            self.delta,
            n * self.sub,
            &force,
        );
        if let Some(x) = stuck {
            return Err(BoundError::Car(format!(
                "the car cannot get past {x:.1} m of the lap"
            )));
        }
        let mut piece_time_s = Vec::with_capacity(n);
        let mut piece_vmax_mps = Vec::with_capacity(n);
        for i in 0..n {
            let b = &beta[i * self.sub..=(i + 1) * self.sub];
            let t: f64 = b
                .windows(2)
                .map(|w| 2.0 * self.delta / (w[0].sqrt() + w[1].sqrt()))
                .sum();
            piece_time_s.push(t);
            piece_vmax_mps.push(b.iter().copied().fold(0.0, f64::max).sqrt());
        }
        let time_s = piece_time_s.iter().sum();
        Ok(Ceiling {
            beta,
            piece_time_s,
            piece_vmax_mps,
            time_s,
        })
    }

    /// The SOC bound by lap position from the floors at the checkpoints (C, non-decreasing).
    fn soc_of(&self, floors: &[f64]) -> impl Fn(f64) -> f64 + '_ {
        let h = self.grid.step_m;
        let checks = self.checks.clone();
        let floors = floors.to_vec();
        let (soc0, cap) = (self.rc.initial_soc, self.rc.capacity_c);
        move |x: f64| {
            let node = (x / h).floor().max(0.0) as usize;
            let k = checks.partition_point(|&c| c <= node).saturating_sub(1);
            soc0 - floors[k] / cap
        }
    }

    /// The charge floors (C) at every attack's checkpoints for races of at most `cap_s` seconds
    /// (infinite: no time cap), from the ceilings `ceil`; `None` if no race is that fast.
    fn floors(&self, ceil: &[Ceiling], cap_s: f64) -> Option<Vec<Vec<f64>>> {
        let rc = &self.rc;
        let h = self.grid.step_m;
        let c = rc.drag_n_per_mps2;
        let drag = rc.wind_speed_mps == 0.0;
        let b = rc.battery_j_per_wheel_j;
        let r = rc.copper_w_per_n2 / rc.controller_efficiency;
        let r_min = rc
            .battery_between(rc.soc_reserve, rc.initial_soc)
            .resistance_ohm;
        let v_min = rc.ocv_hat_v(rc.soc_reserve);
        let dt = self.settings.sim_dt_s;
        let attacks = ceil.len();
        let mut out = Vec::with_capacity(attacks);
        let mut running = 0.0_f64;
        for a in 0..attacks {
            let later = ceil[a + 1..]
                .iter()
                .map(|c| c.time_s)
                .sum::<f64>()
                .max(self.later_s[a]);
            let mut row = Vec::with_capacity(self.checks.len());
            for &node in &self.checks {
                // The pieces before this checkpoint: every earlier attack, then this one's.
                let pieces = (0..a)
                    .flat_map(|p| (0..self.grid.segments.len()).map(move |i| (p, i)))
                    .chain((0..node).map(|i| (a, i)));
                let (mut road, mut tmin, mut vint) = (0.0, 0.0, 0.0);
                let mut caps = Vec::new();
                for (p, i) in pieces {
                    road += self.grid.segments[i].road_work_j;
                    let t = ceil[p].piece_time_s[i];
                    tmin += t;
                    vint += h * ceil[p].piece_vmax_mps[i];
                    caps.push(h / t);
                }
                let rest: f64 = ceil[a].piece_time_s[node..].iter().sum::<f64>() + later;
                let tau = cap_s - rest;
                if tau < tmin {
                    return None;
                }
                let drag_j = if drag && tau.is_finite() && !caps.is_empty() {
                    let time_at = |u: f64| caps.iter().map(|&v| h / v.min(u)).sum::<f64>();
                    let (mut lo, mut hi) = (0.0, caps.iter().copied().fold(0.0, f64::max));
                    for _ in 0..60 {
                        let mid = 0.5 * (lo + hi);
                        if time_at(mid) > tau {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    // `lo` spends at least τ: its drag is at most the least, as a floor must be.
                    let drag: f64 = caps.iter().map(|&v| c * h * v.min(lo).powi(2)).sum();
                    drag - 2.0 * c * self.a_up * dt * vint
                } else {
                    0.0
                };
                let w = (road + drag_j.max(0.0) - self.start_ke_j * (a + 1) as f64).max(0.0);
                let e = b * w + if vint > 0.0 { r * w * w / vint } else { 0.0 };
                running = running.max(self.charge_for(e, tau, r_min, v_min));
                // A counted race ends above the reserve SOC: one that must draw more is none.
                if running > rc.charge_available_c {
                    return None;
                }
                row.push(running);
            }
            out.push(row);
        }
        Some(out)
    }

    /// The least charge (C) that delivers terminal energy `e_j` within `tau_s` seconds: the OCV
    /// envelope's integral `Φ̂(q)` less the least resistive loss `R_min q² / τ` (Cauchy–Schwarz:
    /// `∫ I² dt ≥ q² / t`) must reach it. That difference is concave in `q` and rises up to
    /// `q = τ V_min / 2R_min`, where the bisection stops.
    fn charge_for(&self, e_j: f64, tau_s: f64, r_min: f64, v_min: f64) -> f64 {
        if e_j <= 0.0 {
            return 0.0;
        }
        let rc = &self.rc;
        let g = |q: f64| rc.ocv_integral_j(q) - r_min * q * q / tau_s;
        let mut hi = rc.charge_available_c;
        if r_min > 0.0 {
            hi = hi.min(tau_s * v_min / (2.0 * r_min));
        }
        if g(hi) < e_j {
            // Past `hi` no smaller charge can do: the floor is at least `hi` (the available
            // charge itself if `hi` is it, and the race then exhausts the pack).
            return if hi < rc.charge_available_c {
                hi
            } else {
                f64::INFINITY
            };
        }
        let mut lo = 0.0;
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if g(mid) < e_j {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The ceiling with the SOC held at the start's, the floors of the road work alone (no time
    /// cap: they hold for every race) and the ceilings with them, valid for every race.
    fn uncapped(&self) -> Result<Uncapped, BoundError> {
        let attacks = self.settings.attacks.max(1);
        let held = self.ceiling(&|_| self.rc.initial_soc)?;
        // Without floors even then, no race can count: its road work alone needs more charge
        // than the pack holds above the reserve (the paper's car on three attacks).
        let free = self
            .floors(&vec![held.clone(); attacks], f64::INFINITY)
            .ok_or_else(|| {
                BoundError::Car(
                    "no race counts: its road work alone needs more charge than the pack holds \
                     above the reserve SOC"
                        .into(),
                )
            })?;
        let base = self.ceilings(&free)?;
        Ok((held, free, base))
    }

    /// The ceilings of every attack with the floors `floors`.
    fn ceilings(&self, floors: &[Vec<f64>]) -> Result<Vec<Ceiling>, BoundError> {
        floors
            .iter()
            .map(|f| self.ceiling(&self.soc_of(f)))
            .collect()
    }
}

/// The battery-aware lower bound for `car` on `track` under `settings` (the same settings and
/// validity as the convex bound's; the breaker's heat and the rests are not used).
pub fn battery_bound(
    car: &Car,
    track: &Track,
    settings: &BoundSettings,
    s: &BatteryBoundSettings,
) -> Result<BatteryBound, BoundError> {
    let clock = Instant::now();
    let setup = Setup::new(car, track, settings, s)?;
    let attacks = settings.attacks.max(1);
    let (held, free, base) = setup.uncapped()?;
    let mut solves = 1 + attacks;
    let soc_held_s = attacks as f64 * held.time_s;
    let uncapped_s: f64 = base.iter().map(|c| c.time_s).sum();
    // Bisection on the cap: `lo` is always a bound, `hi` not shown to be one.
    let (mut lo, mut hi) = (uncapped_s, 1.25 * uncapped_s);
    // A trial's rounds start from ceilings valid for every race within its cap: the uncapped
    // ones, or those of the last trial that failed (its cap, `hi`, is above every later one).
    let mut start = base.clone();
    let mut best = (free, base);
    let mut below_known = false;
    for trial in 0..s.trials {
        let known_first = trial == 0 && s.known_bound_s > lo && s.known_bound_s < hi;
        let cap = if known_first {
            s.known_bound_s
        } else {
            0.5 * (lo + hi)
        };
        let mut ceil: Vec<Ceiling> = start.clone();
        let mut time = 0.0_f64;
        let mut floors = None;
        for _ in 0..s.rounds {
            let Some(f) = setup.floors(&ceil, cap) else {
                time = f64::INFINITY;
                break;
            };
            ceil = setup.ceilings(&f)?;
            solves += attacks;
            time = time.max(ceil.iter().map(|c| c.time_s).sum());
            floors = Some(f);
        }
        if time >= cap {
            lo = cap;
            if let Some(f) = floors {
                best = (f, ceil);
            }
        } else if known_first {
            below_known = true;
            break;
        } else {
            hi = cap;
            start = ceil;
        }
    }
    let (floors, ceil) = best;
    let final_soc_max = setup.rc.initial_soc
        - floors.last().and_then(|f| f.last()).copied().unwrap_or(0.0) / setup.rc.capacity_c;
    Ok(BatteryBound {
        time_s: lo,
        attack_times_s: ceil.iter().map(|c| c.time_s).collect(),
        soc_held_s,
        uncapped_s,
        checkpoints_m: setup
            .checks
            .iter()
            .map(|&k| setup.grid.nodes_m[k])
            .collect(),
        floors_c: floors,
        final_soc_max,
        below_known,
        node_speed_mps: ceil
            .iter()
            .map(|c| c.beta.iter().step_by(setup.sub).map(|b| b.sqrt()).collect())
            .collect(),
        solves,
        wall_s: clock.elapsed().as_secs_f64(),
    })
}
