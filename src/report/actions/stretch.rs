//! How a trace becomes stretches: each step's label, the runs of one label that keep their
//! promise, the merge of short runs into a neighbour, and held currents eased along a line.

use super::{COAST_A, HOLD_CURRENT_BAND_A, HOLD_SPEED_BAND_KMH, LIMITED_A, MIN_STRETCH_M};
use crate::sim::lap::Trace;

/// The per-step label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Label {
    Brake,
    Coast,
    Current,
    Speed,
}

fn label(tr: &Trace, i: usize) -> Label {
    if tr.brake_force_n[i] > 0.0 {
        Label::Brake
    } else if tr.battery_current_a[i] <= COAST_A {
        Label::Coast
    } else if tr.motor_current_a[i] < tr.demand_current_a[i] - LIMITED_A {
        Label::Current
    } else {
        Label::Speed
    }
}

/// A stretch while it is being built: its label and the ranges its promise is about.
#[derive(Debug, Clone, Copy)]
pub(super) struct Run {
    pub(super) label: Label,
    pub(super) first: usize,
    pub(super) last: usize,
    pub(super) speed: (f64, f64),
    /// Range of the battery current of the powered steps with the run's own label, A.
    pub(super) current: (f64, f64),
    /// Highest battery current of any step, A.
    pub(super) peak_a: f64,
    /// A current eased from one figure to another (set by [`ramps`]).
    pub(super) ramp: Option<(f64, f64)>,
}

impl Run {
    fn new(tr: &Trace, i: usize) -> Self {
        let v = tr.speed_mps[i] * 3.6;
        let c = tr.battery_current_a[i];
        Run {
            label: label(tr, i),
            first: i,
            last: i + 1,
            speed: (v, v),
            current: if c > COAST_A {
                (c, c)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            },
            peak_a: c,
            ramp: None,
        }
    }

    /// `self` and `other` as one stretch with `self`'s label, if it keeps that label's promise.
    fn join(&self, other: &Run) -> Option<Run> {
        let speed = (
            self.speed.0.min(other.speed.0),
            self.speed.1.max(other.speed.1),
        );
        // Another label's steps count in the current's range only where their label matches:
        // a held current may dip (the hub shifting, the PID easing off) but never exceed it.
        let current = if other.label == self.label {
            (
                self.current.0.min(other.current.0),
                self.current.1.max(other.current.1),
            )
        } else {
            self.current
        };
        let peak_a = self.peak_a.max(other.peak_a);
        let ok = match self.label {
            Label::Speed => speed.1 - speed.0 <= HOLD_SPEED_BAND_KMH,
            Label::Current => {
                current.1 - current.0 <= HOLD_CURRENT_BAND_A && peak_a <= current.1 + COAST_A
            }
            Label::Coast => peak_a <= COAST_A,
            // Braking to a speed: what the car did in between does not change where it ends.
            Label::Brake => true,
        };
        ok.then_some(Run {
            label: self.label,
            first: self.first.min(other.first),
            last: self.last.max(other.last),
            speed,
            current,
            peak_a,
            ramp: None,
        })
    }

    fn length_m(&self, tr: &Trace) -> f64 {
        end_m(tr, self.last) - tr.distance_m[self.first]
    }
}

/// Where step `last` (exclusive end) ends: the next step's start, or the trace's last point.
pub(super) fn end_m(tr: &Trace, last: usize) -> f64 {
    if last < tr.len() {
        tr.distance_m[last]
    } else {
        tr.distance_m[tr.len() - 1]
    }
}

/// The stretches of the trace, merged by the module's rule.
pub(super) fn runs(tr: &Trace) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    for i in 0..tr.len() {
        let r = Run::new(tr, i);
        match out.last_mut() {
            Some(prev) if prev.label == r.label => match prev.join(&r) {
                Some(j) => *prev = j,
                None => out.push(r),
            },
            _ => out.push(r),
        }
    }
    // Merge the shortest short stretch first, until none can be merged.
    let mut stuck = vec![false; out.len()];
    loop {
        let k = (0..out.len())
            .filter(|&k| {
                !stuck[k] && out[k].label != Label::Brake && out[k].length_m(tr) < MIN_STRETCH_M
            })
            .min_by(|&a, &b| out[a].length_m(tr).total_cmp(&out[b].length_m(tr)));
        let Some(k) = k else { break };
        let mut nbrs: Vec<usize> = [k.checked_sub(1), (k + 1 < out.len()).then_some(k + 1)]
            .into_iter()
            .flatten()
            .collect();
        nbrs.sort_by(|&a, &b| out[b].length_m(tr).total_cmp(&out[a].length_m(tr)));
        match nbrs
            .iter()
            .find_map(|&n| out[n].join(&out[k]).map(|j| (n, j)))
        {
            Some((n, j)) => {
                out[n] = j;
                out.remove(k);
                stuck.remove(k);
                // A neighbour that grew may now take what it could not before.
                stuck.iter_mut().for_each(|s| *s = false);
                coalesce(&mut out, &mut stuck);
            }
            None => stuck[k] = true,
        }
    }
    out
}

/// Joins neighbouring held currents that step one way along a straight line (the cap profile
/// is linear between its knots) into one eased current: each joined stretch's figure within
/// ±[`HOLD_CURRENT_BAND_A`]/2 of the line from the first one's to the last one's, by distance.
pub(super) fn ramps(tr: &Trace, runs: Vec<Run>) -> Vec<Run> {
    let mid_a = |r: &Run| 0.5 * (r.current.0 + r.current.1);
    let mid_m = |r: &Run| 0.5 * (tr.distance_m[r.first] + end_m(tr, r.last));
    let fits = |rs: &[Run]| {
        let (a, b) = (&rs[0], &rs[rs.len() - 1]);
        let (ya, yb, xa, xb) = (mid_a(a), mid_a(b), mid_m(a), mid_m(b));
        let up = yb > ya;
        rs.windows(2)
            .all(|w| (mid_a(&w[1]) > mid_a(&w[0])) == up && w[0].last == w[1].first)
            && rs.iter().all(|r| {
                let line = ya + (yb - ya) * (mid_m(r) - xa) / (xb - xa);
                (mid_a(r) - line).abs() <= 0.5 * HOLD_CURRENT_BAND_A
            })
    };
    let mut out: Vec<Run> = Vec::new();
    let mut i = 0;
    while i < runs.len() {
        let mut j = i + 1;
        if runs[i].label == Label::Current {
            while j < runs.len() && runs[j].label == Label::Current && fits(&runs[i..=j]) {
                j += 1;
            }
        }
        let mut r = runs[i];
        if j > i + 1 {
            let last = runs[j - 1];
            r.last = last.last;
            r.speed = runs[i..j]
                .iter()
                .fold(r.speed, |s, x| (s.0.min(x.speed.0), s.1.max(x.speed.1)));
            r.current = (
                runs[i..j]
                    .iter()
                    .map(|x| x.current.0)
                    .fold(f64::INFINITY, f64::min),
                runs[i..j]
                    .iter()
                    .map(|x| x.current.1)
                    .fold(f64::NEG_INFINITY, f64::max),
            );
            r.peak_a = runs[i..j].iter().map(|x| x.peak_a).fold(0.0, f64::max);
            // The figures: those of the first and the last stretch.
            r.ramp = Some((mid_a(&runs[i]), mid_a(&last)));
        }
        out.push(r);
        i = j;
    }
    out
}

/// Joins neighbours with one label where the joined stretch keeps its promise.
fn coalesce(out: &mut Vec<Run>, stuck: &mut Vec<bool>) {
    let mut k = 1;
    while k < out.len() {
        if out[k - 1].label == out[k].label
            && let Some(j) = out[k - 1].join(&out[k])
        {
            out[k - 1] = j;
            out.remove(k);
            stuck.remove(k);
        } else {
            k += 1;
        }
    }
}
