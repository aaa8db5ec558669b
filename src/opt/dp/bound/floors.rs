//! The battery-aware floors on the charge drawn, given to the convex program, which knows the
//! breaker's heat: [`ChargeFloors`], [`floored_bound`] and the later attacks' bounds
//! ([`later_bounds`]) (docs/dp_bound.md, "Both in one bound").

use super::{BatteryBoundSettings, Ceiling, Setup};
use crate::model::Car;
use crate::model::track::Track;
use crate::opt::bound::{BoundError, BoundSettings};

/// The battery-aware floors on the charge drawn, for another bound to use (the convex
/// program's tightening, [`crate::opt::bound::tighten::tightened_bound_with`]): every race of at
/// most a time cap has drawn at least them by each checkpoint (the module's second step). They
/// cost a few ceilings, no solve of a program.
pub struct ChargeFloors<'a> {
    setup: Setup<'a>,
    /// The uncapped ceilings: valid for every race.
    base: Vec<Ceiling>,
    rounds: usize,
}

/// Floors on the cumulative charge drawn, C, by attack and checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Floors {
    /// Checkpoint positions in a lap, m (the first at 0).
    pub checkpoints_m: Vec<f64>,
    /// The floors per attack and checkpoint, C (cumulative over the attacks, non-decreasing).
    pub floors_c: Vec<Vec<f64>>,
}

impl Floors {
    /// The floor at lap position `x_m` of attack `attack` (0-based): the last checkpoint's at or
    /// before it (the charge drawn only grows).
    pub fn at(&self, attack: usize, x_m: f64) -> f64 {
        let k = self
            .checkpoints_m
            .partition_point(|&c| c <= x_m + 1e-9)
            .saturating_sub(1);
        self.floors_c[attack][k]
    }
}

impl<'a> ChargeFloors<'a> {
    /// Sets up the floors of `car` on `track` for the races `settings` describe (the same
    /// settings and validity as the convex bound's).
    pub fn new(
        car: &Car,
        track: &'a Track,
        settings: &'a BoundSettings,
        s: &BatteryBoundSettings,
    ) -> Result<Self, BoundError> {
        let setup = Setup::new(car, track, settings, s)?;
        let (_, _, base) = setup.uncapped()?;
        Ok(Self {
            setup,
            base,
            rounds: s.rounds,
        })
    }

    /// The same floors, knowing that the attacks after attack `a` take at least `later_s[a]`
    /// seconds (from a bound that knows what the ceilings do not, e.g. the convex bound of the
    /// later attacks alone from a cold breaker and the initial SOC): a race of at most `T` then
    /// reaches each point of attack `a` sooner, and must have drawn more.
    pub fn with_later(mut self, later_s: &[f64]) -> Self {
        for (l, &t) in self.setup.later_s.iter_mut().zip(later_s) {
            *l = l.max(t);
        }
        self
    }

    /// The floors of the races of at most `cap_s` seconds (all attacks): `None` when no race is
    /// that fast (the floors' own ceiling takes at least `cap_s`, so `cap_s` is a bound). Each
    /// round's floors come from the last round's ceiling, valid for those races.
    pub fn at_cap(&self, cap_s: f64) -> Result<Option<Floors>, BoundError> {
        let mut ceil = self.base.clone();
        let mut floors = None;
        for _ in 0..self.rounds {
            let Some(f) = self.setup.floors(&ceil, cap_s) else {
                return Ok(None);
            };
            ceil = self.setup.ceilings(&f)?;
            floors = Some(f);
        }
        if ceil.iter().map(|c| c.time_s).sum::<f64>() >= cap_s {
            return Ok(None);
        }
        Ok(floors.map(|floors_c| Floors {
            checkpoints_m: self
                .setup
                .checks
                .iter()
                .map(|&k| self.setup.grid.nodes_m[k])
                .collect(),
            floors_c,
        }))
    }
}

impl ChargeFloors<'_> {
    /// The floors at the convex program's checkpoints `(attack, distance_m)` for races of at
    /// most `cap_s` (a [`crate::opt::bound::tighten::Prior`]).
    pub fn prior(
        &self,
        cap_s: f64,
        checkpoints: &[(usize, f64)],
    ) -> Result<Option<Vec<f64>>, BoundError> {
        Ok(self
            .at_cap(cap_s)?
            .map(|f| checkpoints.iter().map(|&(a, x)| f.at(a, x)).collect()))
    }
}

/// Grid of the convex bounds on the later attacks in [`floored_bound`], m (at least the root's).
pub const LATER_GRID_M: f64 = 20.0;

/// The convex bound of `root` tightened by the battery-aware floors (the convex program knows
/// the breaker's heat, the floors the voltage a fast race has left): `trials` bisection trials on
/// the time cap, one solve each, and with `rounds` > 0 the tightening's own charge solves inside
/// those floors as well (docs/dp_bound.md). `None` when the untightened program does not solve.
pub fn floored_bound(
    car: &Car,
    track: &Track,
    root: &crate::opt::bound::BoundProblem,
    ts: &crate::opt::bound::tighten::TightenSettings,
    bs: &BatteryBoundSettings,
    progress: &(dyn Fn(f64, usize) + Sync),
) -> Result<Option<crate::opt::bound::tighten::TightenedBound>, BoundError> {
    let rs = &root.settings;
    let later_s = later_bounds(car, track, rs);
    let floors = ChargeFloors::new(car, track, rs, bs)?.with_later(&later_s);
    crate::opt::bound::tighten::tightened_bound_with(
        car,
        track,
        root,
        ts,
        &|cap, cps| floors.prior(cap, cps),
        progress,
    )
}

/// Lower bounds on the time of the attacks after each attack of the races `settings` describe,
/// s: the convex bound of that many attacks alone on a grid of at least [`LATER_GRID_M`], from a
/// cold breaker and the initial SOC, the most favourable start they can have (a warmer breaker
/// or a lower SOC only tightens every constraint of the program); 0 after the last attack, and
/// where a bound does not solve.
pub fn later_bounds(car: &Car, track: &Track, settings: &BoundSettings) -> Vec<f64> {
    let attacks = settings.attacks.max(1);
    (0..attacks)
        .map(|a| {
            let k = attacks - 1 - a;
            if k == 0 {
                return 0.0;
            }
            let s = BoundSettings {
                attacks: k,
                initial_breaker: crate::model::breaker::BreakerState::default(),
                grid_step_m: settings.grid_step_m.max(LATER_GRID_M),
                ..settings.clone()
            };
            crate::opt::bound::bound(car, track, &s)
                .ok()
                .and_then(|r| r.time_s())
                .unwrap_or(0.0)
        })
        .collect()
}
