//! The population's strategies as a struct of arrays: knot positions shared by every lane,
//! one row of values per lane, and the light per-lane view the step kernel drives.

use super::BatchError;

use crate::model::lookup::Piece;
use crate::model::profile::Profile;
use crate::model::shift::{
    SectionRule, ShiftInput, ShiftSection, ThresholdShift, Thresholds, propose_by_thresholds,
    propose_in_section,
};
use crate::model::table::{Axis, Table1};
use crate::sim::step::{LapStrategy, ShiftHold, Strategy};

/// Distance knots of a profile shared by the whole population.
#[derive(Debug, Clone, PartialEq)]
pub struct Knots {
    axis: Axis,
}

impl Knots {
    /// Knot positions, m (at least two, strictly increasing).
    pub fn new(what: &'static str, distance_m: Vec<f64>) -> Result<Self, BatchError> {
        Ok(Self {
            axis: Axis::new("distance_m", distance_m)
                .map_err(|source| BatchError::Knots { what, source })?,
        })
    }

    /// Knot positions, m.
    pub fn positions_m(&self) -> &[f64] {
        self.axis.points()
    }

    /// Number of knots.
    pub fn len(&self) -> usize {
        self.axis.points().len()
    }

    /// Always false (a knot axis has at least two points).
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// A population of strategies: shared knot positions and section boundaries, one row of values
/// per lane (struct of arrays).
#[derive(Debug, Clone, PartialEq)]
pub struct StrategyBatch {
    gears: usize,
    target_knots: Knots,
    /// Target speeds, m/s: lane-major, `target_knots.len()` per lane.
    target_mps: Vec<f64>,
    cap_knots: Option<Knots>,
    /// Battery-current caps, A: `cap_knots.len()` per lane.
    cap_a: Vec<f64>,
    /// Up thresholds, rpm: `gears` per lane.
    up_rpm: Vec<f64>,
    /// Down thresholds, rpm: `gears` per lane.
    down_rpm: Vec<f64>,
    /// Section boundaries (start, end), m.
    sections: Vec<(f64, f64)>,
    /// Section rules: `sections.len()` per lane.
    rules: Vec<SectionRule>,
    lanes: usize,
    /// Each row serves this many consecutive lanes (1: one row per lane).
    repeat: usize,
}

/// One lane's strategy values, as pushed into a [`StrategyBatch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneValues<'a> {
    /// Target speed at each target knot, m/s.
    pub target_mps: &'a [f64],
    /// Battery-current cap at each cap knot, A (empty without cap knots).
    pub cap_a: &'a [f64],
    /// Up threshold per gear, rpm.
    pub up_rpm: &'a [f64],
    /// Down threshold per gear, rpm.
    pub down_rpm: &'a [f64],
    /// Rule per section.
    pub rules: &'a [SectionRule],
}

impl StrategyBatch {
    /// An empty population for a car with `gears` gears.
    pub fn new(
        gears: usize,
        target_knots: Knots,
        cap_knots: Option<Knots>,
        sections: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            gears,
            target_knots,
            target_mps: Vec::new(),
            cap_knots,
            cap_a: Vec::new(),
            up_rpm: Vec::new(),
            down_rpm: Vec::new(),
            sections,
            rules: Vec::new(),
            lanes: 0,
            repeat: 1,
        }
    }

    /// Reserves room for `lanes` more lanes.
    pub fn reserve(&mut self, lanes: usize) {
        self.target_mps.reserve(lanes * self.target_knots.len());
        self.cap_a
            .reserve(lanes * self.cap_knots.as_ref().map_or(0, Knots::len));
        self.up_rpm.reserve(lanes * self.gears);
        self.down_rpm.reserve(lanes * self.gears);
        self.rules.reserve(lanes * self.sections.len());
    }

    /// Adds a lane.
    pub fn push(&mut self, v: &LaneValues) -> Result<(), BatchError> {
        let check = |what, expected: usize, got: usize| {
            if expected == got {
                Ok(())
            } else {
                Err(BatchError::Row {
                    what,
                    expected,
                    got,
                })
            }
        };
        check("target_mps", self.target_knots.len(), v.target_mps.len())?;
        check(
            "cap_a",
            self.cap_knots.as_ref().map_or(0, Knots::len),
            v.cap_a.len(),
        )?;
        check("up_rpm", self.gears, v.up_rpm.len())?;
        check("down_rpm", self.gears, v.down_rpm.len())?;
        check("rules", self.sections.len(), v.rules.len())?;
        self.target_mps.extend_from_slice(v.target_mps);
        self.cap_a.extend_from_slice(v.cap_a);
        self.up_rpm.extend_from_slice(v.up_rpm);
        self.down_rpm.extend_from_slice(v.down_rpm);
        self.rules.extend_from_slice(v.rules);
        self.lanes += 1;
        Ok(())
    }

    /// Number of lanes.
    pub fn len(&self) -> usize {
        self.lanes * self.repeat
    }

    /// True without lanes.
    pub fn is_empty(&self) -> bool {
        self.lanes == 0
    }

    /// The same rows, each serving `k` consecutive lanes (lane `i` drives row `i / k`): a
    /// population of candidates raced on `k` sampled cars each, without copies. Push no more rows.
    pub fn repeated(mut self, k: usize) -> Self {
        self.repeat = k.max(1);
        self
    }

    /// Number of gears.
    pub fn gears(&self) -> usize {
        self.gears
    }

    /// Bytes each lane's strategy takes.
    pub fn bytes_per_lane(&self) -> usize {
        (8 * (self.target_knots.len()
            + self.cap_knots.as_ref().map_or(0, Knots::len)
            + 2 * self.gears)
            + std::mem::size_of::<SectionRule>() * self.sections.len())
        .div_ceil(self.repeat)
    }

    /// A light view of lane `i` that the step kernel drives.
    #[inline]
    pub fn lane(&self, i: usize) -> LaneStrategy<'_> {
        let i = i / self.repeat;
        let nt = self.target_knots.len();
        let nc = self.cap_knots.as_ref().map_or(0, Knots::len);
        let g = self.gears;
        let ns = self.sections.len();
        LaneStrategy {
            target_axis: &self.target_knots.axis,
            target_mps: &self.target_mps[i * nt..(i + 1) * nt],
            cap_axis: self.cap_knots.as_ref().map(|k| &k.axis),
            cap_a: &self.cap_a[i * nc..(i + 1) * nc],
            up_rpm: &self.up_rpm[i * g..(i + 1) * g],
            down_rpm: &self.down_rpm[i * g..(i + 1) * g],
            sections: &self.sections,
            rules: &self.rules[i * ns..(i + 1) * ns],
        }
    }

    /// The owned strategy of lane `i`, for the scalar simulator (it drives identically).
    pub fn to_strategy(&self, i: usize) -> Strategy<ThresholdShift> {
        let l = self.lane(i);
        let profile = |axis: &Axis, values: &[f64]| {
            Profile::Table(
                Table1::new("distance_m", axis.points().to_vec(), values.to_vec())
                    .expect("knots are valid"),
            )
        };
        Strategy {
            target_speed_mps: profile(l.target_axis, l.target_mps),
            battery_current_cap_a: l.cap_axis.map(|a| profile(a, l.cap_a)),
            shift: ThresholdShift {
                base: Thresholds {
                    up_rpm: l.up_rpm.to_vec(),
                    down_rpm: l.down_rpm.to_vec(),
                },
                sections: self
                    .sections
                    .iter()
                    .zip(l.rules)
                    .map(|(&(start_m, end_m), &rule)| ShiftSection {
                        start_m,
                        end_m,
                        rule,
                    })
                    .collect(),
            },
        }
    }
}

/// One lane of a [`StrategyBatch`], borrowed.
#[derive(Debug, Clone, Copy)]
pub struct LaneStrategy<'a> {
    target_axis: &'a Axis,
    target_mps: &'a [f64],
    cap_axis: Option<&'a Axis>,
    cap_a: &'a [f64],
    up_rpm: &'a [f64],
    down_rpm: &'a [f64],
    sections: &'a [(f64, f64)],
    rules: &'a [SectionRule],
}

impl LaneStrategy<'_> {
    /// The first section that contains `distance_m` (its rule is the one that holds there).
    #[inline]
    fn section_at(&self, distance_m: f64) -> Option<usize> {
        self.sections
            .iter()
            .position(|&(a, b)| a <= distance_m && distance_m < b)
    }
}

impl LapStrategy for LaneStrategy<'_> {
    #[inline]
    fn target_speed_mps(&self, distance_m: f64) -> f64 {
        let (i, t) = self.target_axis.locate(distance_m);
        Axis::interpolate(self.target_mps, i, t)
    }

    #[inline]
    fn battery_current_cap_a(&self, distance_m: f64) -> Option<f64> {
        self.cap_axis.map(|a| {
            let (i, t) = a.locate(distance_m);
            Axis::interpolate(self.cap_a, i, t)
        })
    }

    #[inline(always)]
    fn target_speed_from(&self, hint: usize, distance_m: f64) -> (f64, usize) {
        let (i, t) = self.target_axis.locate_from(hint, distance_m);
        (Axis::interpolate(self.target_mps, i, t), i)
    }

    #[inline(always)]
    fn battery_current_cap_from(&self, hint: usize, distance_m: f64) -> (Option<f64>, usize) {
        match self.cap_axis {
            None => (None, hint),
            Some(a) => {
                let (i, t) = a.locate_from(hint, distance_m);
                (Some(Axis::interpolate(self.cap_a, i, t)), i)
            }
        }
    }

    /// Between two section ends the same rule holds (the first section that contains the
    /// distance, or none); within it `propose_gear` keeps `gear` while the motor speed is neither
    /// above the up threshold (in a gear below the top) nor below the down one (above the
    /// lowest), and in a section never above its highest gear.
    fn shift_hold(&self, gear: usize, distance_m: f64) -> Option<ShiftHold> {
        let d = distance_m;
        let (mut from_m, mut to_m) = (f64::NEG_INFINITY, f64::INFINITY);
        for &(a, b) in self.sections {
            for end in [a, b] {
                if end <= d {
                    from_m = from_m.max(end);
                } else {
                    to_m = to_m.min(end);
                }
            }
        }
        let last = self.up_rpm.len() - 1;
        let (up, down) = match self.section_at(d) {
            None => (self.up_rpm[gear], self.down_rpm[gear]),
            Some(k) => {
                let rule = &self.rules[k];
                if gear > rule.max_gear {
                    return Some(ShiftHold {
                        from_m,
                        to_m,
                        ..ShiftHold::NONE
                    });
                }
                (rule.up_rpm, rule.down_rpm)
            }
        };
        Some(ShiftHold {
            low_rpm: if gear > 0 { down } else { f64::NEG_INFINITY },
            high_rpm: if gear < last { up } else { f64::INFINITY },
            from_m,
            to_m,
        })
    }

    #[inline(always)]
    fn target_speed_piece(&self, hint: usize, distance_m: f64) -> (Piece<1>, usize) {
        knot_piece(self.target_axis, self.target_mps, hint, distance_m)
    }

    #[inline(always)]
    fn battery_current_cap_piece(
        &self,
        hint: usize,
        distance_m: f64,
        default_a: f64,
    ) -> (Piece<1>, usize) {
        match self.cap_axis {
            None => (Piece::everywhere([default_a]), hint),
            Some(a) => knot_piece(a, self.cap_a, hint, distance_m),
        }
    }

    #[inline]
    fn propose_gear(&self, input: &ShiftInput) -> usize {
        let d = input.distance_m;
        match self.section_at(d) {
            None => propose_by_thresholds(
                self.up_rpm,
                self.down_rpm,
                input.gear,
                input.motor_speed_rpm,
            ),
            Some(k) => propose_in_section(
                &self.rules[k],
                self.up_rpm.len(),
                input.gear,
                input.motor_speed_rpm,
            ),
        }
    }
}

/// The segment of `distance_m` on `axis` (searching forward from `hint`) as a [`Piece`] of the
/// lane's knot `values` ([`Axis::interpolate`]'s start and rise), and the segment found.
#[inline(always)]
fn knot_piece(axis: &Axis, values: &[f64], hint: usize, distance_m: f64) -> (Piece<1>, usize) {
    let (i, _) = axis.locate_from(hint, distance_m);
    let ends = &values[i..i + 2];
    (axis.piece(i, [ends[0]], [ends[1] - ends[0]]), i)
}
