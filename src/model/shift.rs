//! Gear-shift strategies.
//!
//! A strategy proposes a gear from the current gear, the motor speed and the position on the lap;
//! the step kernel applies the timing rules (a minimum time between shifts, an optional shift
//! duration without drive) and moves one gear at a time. The paper's strategy is
//! [`ThresholdShift`]: up above 3000 rpm, down below 1500 rpm, here configurable per gear and per
//! track section (so that "hold a low gear on the climb" is a section with no upshift).

/// What a shift strategy sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftInput {
    /// Current gear, 0-based.
    pub gear: usize,
    /// Motor speed in the current gear, rpm.
    pub motor_speed_rpm: f64,
    /// Position on the lap, m.
    pub distance_m: f64,
}

/// A gear-shift strategy. `propose` returns the gear it wants next (one step up, one step down,
/// or the same); the kernel decides when the shift may happen.
pub trait ShiftPolicy {
    /// Proposed gear, 0-based.
    fn propose(&self, input: &ShiftInput) -> usize;
}

/// Up/down thresholds for every gear, rpm. `up_rpm[g]` applies in gear g (the last gear never
/// shifts up); `down_rpm[g]` applies in gear g (the first gear never shifts down).
#[derive(Debug, Clone, PartialEq)]
pub struct Thresholds {
    /// Shift up above this motor speed, per gear, rpm.
    pub up_rpm: Vec<f64>,
    /// Shift down below this motor speed, per gear, rpm.
    pub down_rpm: Vec<f64>,
}

impl Thresholds {
    /// The same pair for all `gears` gears.
    pub fn uniform(gears: usize, up_rpm: f64, down_rpm: f64) -> Self {
        Self {
            up_rpm: vec![up_rpm; gears],
            down_rpm: vec![down_rpm; gears],
        }
    }
}

/// The paper's rule with per-gear thresholds: one gear up above `up_rpm[gear]`, one down below
/// `down_rpm[gear]`, else stay. Shared by [`ThresholdShift`] and the batch simulator's lanes.
#[inline]
pub fn propose_by_thresholds(up_rpm: &[f64], down_rpm: &[f64], gear: usize, rpm: f64) -> usize {
    let last = up_rpm.len() - 1;
    if gear < last && rpm > up_rpm[gear] {
        gear + 1
    } else if gear > 0 && rpm < down_rpm[gear] {
        gear - 1
    } else {
        gear
    }
}

/// The rule inside a section: above the section's highest gear shift down one gear; else the
/// section's thresholds (the same for every gear), never above its highest gear.
#[inline]
pub fn propose_in_section(section: &SectionRule, gears: usize, gear: usize, rpm: f64) -> usize {
    if gear > section.max_gear {
        return gear - 1;
    }
    let last = gears - 1;
    let g = if gear < last && rpm > section.up_rpm {
        gear + 1
    } else if gear > 0 && rpm < section.down_rpm {
        gear - 1
    } else {
        gear
    };
    g.min(section.max_gear)
}

/// A jump shift (several gears, one pause): the one-gear proposals of `propose` (from a gear and
/// the motor speed in it) followed on in the direction of `first`, the proposal from `gear` at
/// `rpm`, each at the motor speed in the gear reached (`rpm_per_mps` per gear), up to
/// `max_gears` gears from `gear`. So a jump lands where a run of one-gear shifts at this speed
/// would settle, in one shift. `max_gears` ≤ 1 keeps `first`.
#[inline]
pub fn jump_gear(
    propose: impl Fn(usize, f64) -> usize,
    rpm_per_mps: &[f64],
    gear: usize,
    rpm: f64,
    first: usize,
    max_gears: usize,
) -> usize {
    if first == gear || max_gears <= 1 {
        return first;
    }
    let speed_mps = rpm / rpm_per_mps[gear];
    let up = first > gear;
    let mut g = first;
    while g.abs_diff(gear) < max_gears {
        let next = propose(g, speed_mps * rpm_per_mps[g]);
        if (up && next > g) || (!up && next < g) {
            g = next;
        } else {
            break;
        }
    }
    if up {
        g.min(gear + max_gears)
    } else {
        g.max(gear.saturating_sub(max_gears))
    }
}

/// Thresholds and gear limit that apply inside a track section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionRule {
    /// Shift up above this motor speed, rpm.
    pub up_rpm: f64,
    /// Shift down below this motor speed, rpm.
    pub down_rpm: f64,
    /// Highest gear allowed (0-based); a lower gear is held there.
    pub max_gear: usize,
}

/// A track section with its own thresholds and allowed gear range.
#[derive(Debug, Clone, PartialEq)]
pub struct ShiftSection {
    /// Section start on the lap, m.
    pub start_m: f64,
    /// Section end on the lap, m (exclusive).
    pub end_m: f64,
    /// What applies inside it.
    pub rule: SectionRule,
}

/// The paper's threshold strategy with per-gear and optional per-section thresholds.
#[derive(Debug, Clone, PartialEq)]
pub struct ThresholdShift {
    /// Thresholds outside any section.
    pub base: Thresholds,
    /// Sections (non-overlapping); empty for a global strategy.
    pub sections: Vec<ShiftSection>,
}

impl ThresholdShift {
    /// The sections' spans `(start_m, end_m)`, in order (as a strategy batch shares them).
    pub fn section_spans(&self) -> Vec<(f64, f64)> {
        self.sections.iter().map(|t| (t.start_m, t.end_m)).collect()
    }

    /// The sections' rules, in order (as a lane of a strategy batch holds them).
    pub fn section_rules(&self) -> Vec<SectionRule> {
        self.sections.iter().map(|t| t.rule).collect()
    }

    /// Global thresholds for `gears` gears: the paper's strategy is `global(8, 3000.0, 1500.0)`.
    pub fn global(gears: usize, up_rpm: f64, down_rpm: f64) -> Self {
        Self {
            base: Thresholds::uniform(gears, up_rpm, down_rpm),
            sections: Vec::new(),
        }
    }
}

impl ShiftPolicy for ThresholdShift {
    #[inline]
    fn propose(&self, input: &ShiftInput) -> usize {
        // Sections are few (a handful): a linear scan is cheaper than anything cleverer.
        let section = self
            .sections
            .iter()
            .find(|s| s.start_m <= input.distance_m && input.distance_m < s.end_m);
        match section {
            None => propose_by_thresholds(
                &self.base.up_rpm,
                &self.base.down_rpm,
                input.gear,
                input.motor_speed_rpm,
            ),
            Some(s) => propose_in_section(
                &s.rule,
                self.base.up_rpm.len(),
                input.gear,
                input.motor_speed_rpm,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(gear: usize, rpm: f64) -> ShiftInput {
        ShiftInput {
            gear,
            motor_speed_rpm: rpm,
            distance_m: 0.0,
        }
    }

    #[test]
    fn paper_thresholds_with_hysteresis() {
        let s = ThresholdShift::global(8, 3000.0, 1500.0);
        assert_eq!(s.propose(&at(2, 3001.0)), 3);
        assert_eq!(s.propose(&at(2, 3000.0)), 2);
        assert_eq!(s.propose(&at(2, 2000.0)), 2);
        assert_eq!(s.propose(&at(2, 1500.0)), 2);
        assert_eq!(s.propose(&at(2, 1499.0)), 1);
        assert_eq!(s.propose(&at(0, 100.0)), 0);
        assert_eq!(s.propose(&at(7, 9000.0)), 7);
    }

    #[test]
    fn a_jump_lands_where_one_gear_shifts_would_settle() {
        let s = ThresholdShift::global(8, 3000.0, 1500.0);
        // Ratios growing 20 % a gear: at 5 m/s gear 5 (0-based 4) turns 1000 rpm.
        let rpm_per_mps: Vec<f64> = (0..8).map(|g| 200.0 * 1.2f64.powi(4 - g)).collect();
        let propose = |g: usize, rpm: f64| s.propose(&at(g, rpm));
        let rpm = 5.0 * rpm_per_mps[4];
        let first = propose(4, rpm);
        assert_eq!(first, 3);
        // One gear at a time keeps the first proposal.
        assert_eq!(jump_gear(propose, &rpm_per_mps, 4, rpm, first, 1), 3);
        // Down while the motor turns below 1500 rpm: 1000 · 1.2^k ≥ 1500 first at k = 3.
        let g = jump_gear(propose, &rpm_per_mps, 4, rpm, first, 7);
        assert_eq!(g, 1);
        assert!(5.0 * rpm_per_mps[g] >= 1500.0 && 5.0 * rpm_per_mps[g + 1] < 1500.0);
        // At most two gears.
        assert_eq!(jump_gear(propose, &rpm_per_mps, 4, rpm, first, 2), 2);
        // Up from gear 1 at 20 m/s.
        let rpm = 20.0 * rpm_per_mps[0];
        let g = jump_gear(propose, &rpm_per_mps, 0, rpm, propose(0, rpm), 8);
        assert!(20.0 * rpm_per_mps[g] <= 3000.0 && 20.0 * rpm_per_mps[g - 1] > 3000.0);
    }

    #[test]
    fn section_holds_low_gear() {
        let mut s = ThresholdShift::global(8, 3000.0, 1500.0);
        s.sections.push(ShiftSection {
            start_m: 1250.0,
            end_m: 1500.0,
            rule: SectionRule {
                up_rpm: 3600.0,
                down_rpm: 1500.0,
                max_gear: 2,
            },
        });
        let mut i = at(4, 2000.0);
        i.distance_m = 1300.0;
        assert_eq!(s.propose(&i), 3);
        i.gear = 2;
        i.motor_speed_rpm = 3500.0;
        assert_eq!(s.propose(&i), 2);
        i.distance_m = 1000.0;
        assert_eq!(s.propose(&i), 3);
        i.distance_m = 1500.0;
        assert_eq!(s.propose(&i), 3);
    }
}
