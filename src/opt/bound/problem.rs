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

mod rows;
mod segment;

use self::rows::Rows;
use super::BoundSettings;
use super::conic::{Affine, ConicBuilder, ConicData, RowRef};
use super::grid::Grid;
use super::limits::RelaxedCar;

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
    let rows = Rows::new(rc, grid, settings, cbox);
    let (l, n, attacks) = (&rows.layout, rows.n, rows.attacks);
    let mut cb = ConicBuilder::new(l.len());
    let mut segment_battery = Vec::with_capacity(attacks * n);
    let mut cp = 0;
    for a in 0..attacks {
        rows.nodes(&mut cb, a);
        for i in 0..n {
            rows.kinematics(&mut cb, a, i);
            rows.traction(&mut cb, a, i);
            let (bat, _) = rows.battery(a, i);
            rows.cutoff(&mut cb, a, i, &bat);
            segment_battery.push((bat.ocv_v, bat.resistance_ohm));
            rows.gears(&mut cb, a, i, &bat);
            rows.charge(&mut cb, a, i, &bat);
        }
        rows.time_limit(&mut cb, a);
        rows.breaker(&mut cb, a);
        rows.checkpoints(&mut cb, a, &mut cp);
    }
    rows.race_time_cap(&mut cb);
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
        layout: rows.layout,
        energy_row,
        charge_row,
        energy_terms: rows.energy_terms,
        energy_t: rows.energy_t,
        segment_battery,
        per_chunk: rows.per_chunk,
    }
}
