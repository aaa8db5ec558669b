//! Tightening the bound by partitioning the races on the charge they have drawn.
//!
//! The program takes the battery of each segment at its most favourable over the SOC range the
//! segment can be in, and without more knowledge that range starts at the a-priori SOC (R5): the
//! cut-off current and the open-circuit voltage are those of a nearly full pack all race long.
//! A race that has drawn at least `L` coulombs by a checkpoint has at most `SOC₀ − L/C` after it,
//! so a floor on the cumulative charge tightens every later segment's battery.
//!
//! **Partition.** Take floors `L_k` at a set of checkpoints `k₁ < k₂ < …` (in time order). Every
//! race either draws at least `L_k` by every one of them, or there is a first checkpoint `k` where
//! it draws less. So the races split into the *main* piece (all floors) and one piece per `k`
//! (the floors before `k`, and the ceiling `Q_k ≤ L_k`). The pieces cover every race, so the
//! least of their bounds is a bound. In the main piece the floors lower the later segments'
//! battery; in piece `k` the ceiling starves the attacks before `k` (the program's charge is at
//! least what its energy needs, R5). Neither piece contains the unpartitioned optimum when the
//! floors sit just below its charge.
//!
//! **Branch and bound.** Each piece is again a box of floors and ceilings and splits the same
//! way, at floors `L + φ (Q* − L)` between its floor `L` and its own solution's least charge
//! `Q*` ([`PartitionSettings::floor_fraction`] is `φ`). The lowest open piece is split
//! first; the bound is the lowest open piece's bound, so it only rises, and it is valid after any
//! number of splits. A piece whose solve does not finish keeps its parent's bound (a subset's
//! bound is at least its superset's); an infeasible piece holds no race and closes.
//!
//! The work is a fixed number of solves, so that the result does not depend on the machine.

use std::cmp::Ordering;

use rayon::prelude::*;

use super::problem::ChargeBox;
use super::{BoundError, BoundProblem, BoundSettings, BoundStatus};
use crate::model::Car;
use crate::model::track::Track;

/// How the partition proceeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PartitionSettings {
    /// Most solves in all (the first, unpartitioned one included).
    pub max_solves: usize,
    /// Where the new floor sits between the piece's floor (0) and its solution's charge (1).
    pub floor_fraction: f64,
    /// Split at every this many checkpoints.
    pub checkpoint_stride: usize,
    /// Split only at checkpoints at or after this share of the race's checkpoints (the cut-off
    /// binds late, and early splits cost solves).
    pub from_share: f64,
}

impl Default for PartitionSettings {
    fn default() -> Self {
        Self {
            max_solves: 40,
            floor_fraction: 0.9,
            checkpoint_stride: 4,
            from_share: 0.6,
        }
    }
}

/// The bound after partitioning.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PartitionBound {
    /// Lower bound on the race time, s: the least bound of the open pieces.
    pub time_s: f64,
    /// The unpartitioned bound on the same grid, s.
    pub unpartitioned_s: f64,
    /// Solves made.
    pub solves: usize,
    /// Open pieces at the end.
    pub open_pieces: usize,
    /// Pieces closed as infeasible.
    pub closed_pieces: usize,
    /// Wall time, s.
    pub wall_s: f64,
    /// The open pieces and their bounds (s), which together hold every race.
    #[serde(skip)]
    pub pieces: Vec<(ChargeBox, f64)>,
}

struct Piece {
    cbox: ChargeBox,
    bound_s: f64,
    /// The solution's checkpoint charges, C (`None`: not solved; the piece cannot split).
    charge_c: Option<Vec<f64>>,
}

fn solve_piece(
    car: &Car,
    track: &Track,
    settings: &BoundSettings,
    cbox: ChargeBox,
    parent_s: f64,
) -> Result<Option<Piece>, BoundError> {
    let r = BoundProblem::in_box(car, track, settings, &cbox)?.solve()?;
    Ok(match (r.status, r.solution) {
        (BoundStatus::Infeasible, _) => None,
        (BoundStatus::Solved | BoundStatus::AlmostSolved, Some(s)) => Some(Piece {
            cbox,
            bound_s: s.total_time_s.max(parent_s),
            charge_c: Some(s.checkpoint_charge_c),
        }),
        _ => Some(Piece {
            cbox,
            bound_s: parent_s,
            charge_c: None,
        }),
    })
}

/// The children of `piece`: the main piece and one per split checkpoint (see the module).
fn split(piece: &Piece, points: &[usize], fraction: f64) -> Vec<ChargeBox> {
    let Some(q) = &piece.charge_c else {
        return Vec::new();
    };
    // The box with an entry per checkpoint; the floors implied so far (monotone in time), and
    // the split levels strictly inside them.
    let mut main = piece.cbox.clone();
    main.lower_c.resize(q.len(), 0.0);
    main.upper_c.resize(q.len(), f64::INFINITY);
    let mut levels = Vec::new();
    let mut running = 0.0f64;
    for (c, &qc) in q.iter().enumerate() {
        running = running.max(main.lower_c[c]);
        let top = qc.min(main.upper_c[c]);
        if points.contains(&c) && top > running * (1.0 + 1e-6) + 1e-6 {
            levels.push((c, running + fraction * (top - running)));
        }
    }
    if levels.is_empty() {
        return Vec::new();
    }
    let mut children = Vec::with_capacity(levels.len() + 1);
    for &(c, l) in &levels {
        let mut child = main.clone();
        child.upper_c[c] = child.upper_c[c].min(l);
        children.push(child);
        main.lower_c[c] = main.lower_c[c].max(l);
    }
    children.push(main);
    children
}

/// Partitions the races on their charge and returns the least bound over the pieces after at
/// most `ps.max_solves` solves. `progress` is called after each round with the current bound
/// and the solves made.
pub fn partition_bound(
    car: &Car,
    track: &Track,
    settings: &BoundSettings,
    ps: &PartitionSettings,
    progress: &(dyn Fn(f64, usize) + Sync),
) -> Result<Option<PartitionBound>, BoundError> {
    let t0 = std::time::Instant::now();
    let Some(root) = solve_piece(car, track, settings, ChargeBox::default(), 0.0)? else {
        return Ok(None);
    };
    if root.charge_c.is_none() {
        return Ok(None);
    }
    let unpartitioned_s = root.bound_s;
    let k = root.charge_c.as_ref().map_or(0, Vec::len);
    let first = ((ps.from_share * k as f64).floor() as usize).min(k);
    let stride = ps.checkpoint_stride.max(1);
    // The last checkpoint ends the race: the charge budget bounds it already.
    let points: Vec<usize> = (first..k.saturating_sub(1))
        .filter(|c| (c + 1 - first) % stride == 0)
        .collect();
    let mut open = vec![root];
    let (mut solves, mut closed) = (1usize, 0usize);
    progress(unpartitioned_s, solves);
    // The lowest open piece that can still split.
    while let Some(pos) = open
        .iter()
        .enumerate()
        .filter(|(_, p)| p.charge_c.is_some())
        .min_by(|a, b| {
            a.1.bound_s
                .partial_cmp(&b.1.bound_s)
                .unwrap_or(Ordering::Equal)
        })
        .map(|(i, _)| i)
    {
        let lowest = open.iter().map(|p| p.bound_s).fold(f64::INFINITY, f64::min);
        if open[pos].bound_s > lowest {
            // The lowest piece cannot split: the bound cannot rise.
            break;
        }
        let children = split(&open[pos], &points, ps.floor_fraction);
        if children.is_empty() || solves + children.len() > ps.max_solves {
            break;
        }
        let parent = open.swap_remove(pos);
        solves += children.len();
        let solved: Vec<Result<Option<Piece>, BoundError>> = children
            .into_par_iter()
            .map(|b| solve_piece(car, track, settings, b, parent.bound_s))
            .collect();
        for s in solved {
            match s? {
                Some(p) => open.push(p),
                None => closed += 1,
            }
        }
        progress(
            open.iter().map(|p| p.bound_s).fold(f64::INFINITY, f64::min),
            solves,
        );
    }
    let time_s = open.iter().map(|p| p.bound_s).fold(f64::INFINITY, f64::min);
    let open_pieces = open.len();
    let pieces = open.into_iter().map(|p| (p.cbox, p.bound_s)).collect();
    Ok(Some(PartitionBound {
        pieces,
        time_s,
        unpartitioned_s,
        solves,
        open_pieces,
        closed_pieces: closed,
        wall_s: t0.elapsed().as_secs_f64(),
    }))
}
