//! A transition's drive, shared across the stages that have the same pack state and cap
//! (docs/dp.md, "Work shared across stages").
//!
//! A transition ([`Problem::step_at`]) is the drive ([`Problem::drive`]: the low-voltage cutback,
//! the delivered current, the motor map and the gear's force, which depend on the pack's state,
//! the cap, the speed and the control, not on the road) and the motion over the stage
//! ([`Problem::motion`], under the road load at the speed). On the speed grid the backward pass
//! keeps each speed point's drives while its stages share the SOC and the cap.

use super::solve::{Problem, Step};
use crate::model::battery::PackState;
use crate::model::vehicle::RoadLoad;

/// The controller's and the motor's side of a control ([`Problem::drive`]): what a transition
/// takes from the pack and the motor, independent of the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Drive {
    /// Wheel force, N.
    pub(crate) tractive_n: f64,
    /// Battery current, A.
    pub(crate) i_b: f64,
    /// Terminal voltage, V.
    pub(crate) v_b: f64,
    /// A limit of the controller held the motor current below the demand: every higher demand
    /// in the same gear gives this same drive (`Controller::deliver`'s limits do not depend on
    /// the demand).
    pub(crate) limited: bool,
}

/// The drives of one speed-grid point, one per control, each computed when first asked at a
/// pack state and cap and kept while they hold: a backward pass's stages that share the SOC and
/// the cap (every stage of the first pass, whose SOC is the start's; coasting stages later)
/// compute each only once. The same function of the same inputs: the values are unchanged.
#[derive(Debug, Clone)]
pub(super) struct DriveRow {
    /// The stamp each entry was computed at (0: never).
    stamp: Vec<u32>,
    drive: Vec<Option<Drive>>,
}

impl DriveRow {
    pub(super) fn new(controls: usize) -> Self {
        Self {
            stamp: vec![0; controls],
            drive: vec![None; controls],
        }
    }
}

/// Stamps of the pack state and cap a backward pass's stages are solved at: a new stamp when
/// either changes, so that the [`DriveRow`]s are recomputed.
#[derive(Debug, Default)]
pub(super) struct DriveStamp {
    stamp: u32,
    at: Option<(f64, f64)>,
}

impl DriveStamp {
    /// The stamp of a stage at `soc` under the cap `cap_a`.
    pub(super) fn of(&mut self, soc: f64, cap_a: f64) -> u32 {
        // Bitwise equality: the same inputs give the same drives.
        let key = (soc, cap_a);
        if self
            .at
            .is_none_or(|(s, c)| s.to_bits() != soc.to_bits() || c.to_bits() != cap_a.to_bits())
        {
            self.stamp += 1;
            self.at = Some(key);
        }
        self.stamp
    }
}

/// The transitions from grid speed `v` over stage `k` at one pack state and cap: the road load
/// at `v` computed once, the drives taken from (or put into) the speed point's [`DriveRow`].
/// Each step equals [`Problem::step_at`]'s under the stage's cap bit for bit.
pub(super) struct GridSteps<'r> {
    k: usize,
    h: f64,
    v: f64,
    /// Above the envelope: only coasting, with the automatic brake.
    above: bool,
    load: RoadLoad,
    pack: PackState,
    cap_a: f64,
    stamp: u32,
    row: &'r mut DriveRow,
}

impl<'r> GridSteps<'r> {
    /// The steps of stage `k` of `p` from `v` with the pack at `pack`, the stage's cap, and the
    /// drives of stamp `stamp` in `row`.
    #[inline]
    pub(super) fn new(
        p: &Problem,
        k: usize,
        pack: &PackState,
        v: f64,
        stamp: u32,
        row: &'r mut DriveRow,
    ) -> Self {
        let road = &p.roads[k];
        Self {
            k,
            h: p.nodes[k + 1] - p.nodes[k],
            v,
            above: v > road.speed_limit_mps,
            load: p.load(road, v),
            pack: *pack,
            cap_a: p.stage_cap_a[k],
            stamp,
            row,
        }
    }

    /// The step of control `c` (an index into `p.controls`).
    #[inline]
    pub(super) fn step(&mut self, p: &Problem, c: usize) -> Option<Step> {
        self.step_limited(p, c).map(|(s, _)| s)
    }

    /// The step of control `c`, and whether the controller limited its demand (then every higher
    /// level in its gear gives the same step: [`Drive::limited`]).
    #[inline]
    pub(super) fn step_limited(&mut self, p: &Problem, c: usize) -> Option<(Step, bool)> {
        let control = p.controls[c];
        if self.above {
            return if control.gear.is_none() {
                p.brake(self.k, self.v, &self.pack).map(|s| (s, false))
            } else {
                None
            };
        }
        let d = if self.row.stamp[c] == self.stamp {
            self.row.drive[c]
        } else {
            let d = p.drive(&self.pack, self.v, control, self.cap_a);
            self.row.stamp[c] = self.stamp;
            self.row.drive[c] = d;
            d
        };
        let d = d?;
        p.motion(self.h, self.v, d, &self.load)
            .map(|s| (s, d.limited))
    }
}
