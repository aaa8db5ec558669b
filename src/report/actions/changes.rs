//! What a recovered plan changes against the plan, stretch by stretch.

use super::{Action, ActionRow, nearest_corner};
use crate::model::track::Corner;

/// One difference between two lists of the same lap (a recovered plan against the plan).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Change {
    /// Start, m.
    pub from_m: f64,
    /// End, m.
    pub to_m: f64,
    /// What the new list does there.
    pub new: Action,
    /// What the plan does there.
    pub plan: Action,
}

impl Change {
    /// The change in a driver's words, with where (`from 1520 m (T3) to 2410 m (T7)`).
    pub fn words(&self, corners: &[Corner], lap_m: f64) -> String {
        let at = |d: f64| format!("{d:.0} m ({})", nearest_corner(corners, lap_m, d));
        format!(
            "{} instead of {} from {} to {}",
            self.new.words(),
            self.plan.words(),
            at(self.from_m),
            at(self.to_m)
        )
    }

    /// Its length, m.
    pub fn length_m(&self) -> f64 {
        self.to_m - self.from_m
    }
}

/// True if the driver would do something different: another action, or the same with a figure
/// that differs by at least 0.1 A or 1 km/h.
fn differs(a: &Action, b: &Action) -> bool {
    match (a, b) {
        (Action::HoldSpeed { speed_kmh: x }, Action::HoldSpeed { speed_kmh: y })
        | (Action::Brake { to_kmh: x }, Action::Brake { to_kmh: y }) => (x - y).abs() >= 1.0,
        (
            Action::HoldCurrent {
                current_a: x0,
                to_a: x1,
            },
            Action::HoldCurrent {
                current_a: y0,
                to_a: y1,
            },
        ) => (x0 - y0).abs() >= 0.1 || (x1 - y1).abs() >= 0.1,
        (Action::Coast, Action::Coast) => false,
        _ => true,
    }
}

/// Where `new` (a list of the same lap) tells the driver something else than `plan`: each
/// stretch of `new` against the plan's stretch at its middle, shift rows left out; neighbours
/// with the same kind of change are one change.
pub fn changes(plan: &[ActionRow], new: &[ActionRow]) -> Vec<Change> {
    let stretches = |rows: &[ActionRow]| -> Vec<ActionRow> {
        rows.iter()
            .filter(|r| !matches!(r.action, Action::Shift { .. }))
            .cloned()
            .collect()
    };
    let (plan, new) = (stretches(plan), stretches(new));
    let mut out: Vec<Change> = Vec::new();
    for r in &new {
        let mid = 0.5 * (r.start_m + r.end_m);
        let Some(p) = plan
            .iter()
            .find(|p| p.start_m <= mid && mid <= p.end_m)
            .or_else(|| plan.last())
        else {
            continue;
        };
        if !differs(&r.action, &p.action) {
            continue;
        }
        let same_kind =
            |a: &Action, b: &Action| std::mem::discriminant(a) == std::mem::discriminant(b);
        match out.last_mut() {
            Some(c)
                if c.to_m >= r.start_m - 1.0
                    && same_kind(&c.new, &r.action)
                    && same_kind(&c.plan, &p.action) =>
            {
                // The figures are those of a part longer than all before it together.
                if r.end_m - r.start_m > c.length_m() {
                    c.new = r.action;
                    c.plan = p.action;
                }
                c.to_m = r.end_m;
            }
            _ => out.push(Change {
                from_m: r.start_m,
                to_m: r.end_m,
                new: r.action,
                plan: p.action,
            }),
        }
    }
    out
}
