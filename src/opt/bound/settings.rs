//! What the bound is asked: the settings, from the car and the race rules, and their checks.

use super::BoundError;
use crate::model::Car;
use crate::model::breaker::BreakerState;
use crate::model::track::Track;
use crate::sim::race::{AttackStart, RaceRules};
use crate::sim::{LapStart, SimSettings};

/// How each attack starts.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum BoundStart {
    /// From rest on the line.
    Standing,
    /// Crossing the line at `speed_mps` (valid for strategies that start no faster).
    Flying {
        /// Speed at the line, m/s.
        speed_mps: f64,
    },
}

/// Settings of the bound.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BoundSettings {
    /// Grid step, m (default 5; the lap is split into equal segments no longer than this).
    pub grid_step_m: f64,
    /// Number of attacks (1: a lap; 3: the race).
    pub attacks: usize,
    /// Start of each attack.
    pub start: BoundStart,
    /// SOC at the start of the first attack.
    pub initial_soc: f64,
    /// Breaker heat at the start of the first attack.
    #[serde(skip)]
    pub initial_breaker: BreakerState,
    /// SOC the race must end at or above (default 0: valid for any reserve).
    pub soc_reserve: f64,
    /// Terminal energy budget over all attacks, J (default: the OCV integral between the initial
    /// and the reserve SOC).
    pub energy_budget_j: Option<f64>,
    /// Battery-current cap, A. For validity it must be at least the largest battery current any
    /// compared strategy may draw: the largest value of its `battery_current_cap_a` profile, or
    /// the controller's `battery_current_limit_a` for a strategy without one (default).
    pub battery_current_cap_a: f64,
    /// Use the track's cornering envelope (through the speed ceiling) when it has one.
    pub cornering: bool,
    /// Add the breaker's heat constraints (its two thermal nodes, integrated per chunk).
    pub breaker_heat_limit: bool,
    /// Largest breaker heat a counted race reaches, as a fraction of the trip heat (1: up to the
    /// trip; the race rule `max_breaker_heat` when it is below 1).
    pub breaker_heat_margin: f64,
    /// Rest between attacks, s, over which the breaker cools with no current (infinite: every
    /// attack starts cold, valid whatever the rest).
    pub rest_s: f64,
    /// Step of the simulator the bound must be valid for, s (0: the continuous model).
    pub sim_dt_s: f64,
    /// Distance between SOC checkpoints, m.
    pub soc_checkpoint_m: f64,
    /// Time after which the simulator ends a lap unfinished, s (infinite: none).
    pub lap_time_limit_s: f64,
    /// Tangent lines of the cut-off current as a function of the charge drawn, per segment (R5;
    /// 0: none; default 4).
    pub cutoff_lines: usize,
    /// Solver iteration limit.
    pub max_iterations: u32,
    /// Solver time limit, s.
    pub solver_time_limit_s: f64,
    /// Refine every linear solve of the interior-point method (clarabel's default). Without it a
    /// solve runs unrefined first, at the same tolerances, and again refined only if it does not
    /// end solved: a third less work on kv40's race, and a bound that moves only within the
    /// solver's tolerance (docs/pipeline.md).
    pub kkt_refinement: bool,
    /// Every solve stops by this instant at the latest (its time limit is what is left when it
    /// starts; `None`: only `solver_time_limit_s`).
    #[serde(skip)]
    pub solver_deadline: Option<std::time::Instant>,
}

impl BoundSettings {
    /// Defaults for `car` starting a single standing lap at `initial_soc` with a cold breaker.
    pub fn new(car: &Car, initial_soc: f64) -> Self {
        Self {
            grid_step_m: 5.0,
            attacks: 1,
            start: BoundStart::Standing,
            initial_soc,
            initial_breaker: BreakerState::default(),
            soc_reserve: 0.0,
            energy_budget_j: None,
            battery_current_cap_a: car.controller.battery_current_limit_a,
            cornering: true,
            breaker_heat_limit: true,
            breaker_heat_margin: 1.0,
            rest_s: f64::INFINITY,
            sim_dt_s: 0.05,
            soc_checkpoint_m: 250.0,
            lap_time_limit_s: f64::INFINITY,
            cutoff_lines: 4,
            max_iterations: 200,
            solver_time_limit_s: f64::INFINITY,
            kkt_refinement: true,
            solver_deadline: None,
        }
    }

    /// Defaults for a lap of `car` simulated with `sim` (its step and lap time limit) from
    /// `start` (its SOC and breaker heat): a standing start, or with `flying` a flying one at
    /// `start.speed_mps`.
    pub fn for_lap(car: &Car, sim: &SimSettings, start: &LapStart, flying: bool) -> Self {
        let mut s = Self::new(car, start.soc);
        s.initial_breaker = start.breaker;
        s.sim_dt_s = sim.dt_s;
        s.lap_time_limit_s = sim.time_limit_s;
        s.start = if flying {
            BoundStart::Flying {
                speed_mps: start.speed_mps,
            }
        } else {
            BoundStart::Standing
        };
        s
    }

    /// Settings for the race `rules` of `car` simulated with `sim`, valid for every strategy
    /// whose battery-current cap never exceeds `battery_current_cap_a` and whose flying start (if
    /// the race has one and leaves its speed to the strategy) is no faster than
    /// `max_flying_speed_mps`.
    pub fn for_race(
        car: &Car,
        sim: &SimSettings,
        rules: &RaceRules,
        battery_current_cap_a: f64,
        max_flying_speed_mps: f64,
    ) -> Self {
        let mut s = Self::new(car, rules.initial_soc);
        s.sim_dt_s = sim.dt_s;
        s.lap_time_limit_s = sim.time_limit_s;
        s.attacks = rules.attacks;
        s.soc_reserve = rules.soc_reserve.min(rules.initial_soc * 0.999);
        s.energy_budget_j = rules.energy_budget_wh.map(|wh| wh * 3600.0);
        s.battery_current_cap_a = battery_current_cap_a;
        s.start = match rules.start {
            AttackStart::Standing => BoundStart::Standing,
            AttackStart::Flying(Some(v)) => BoundStart::Flying { speed_mps: v },
            AttackStart::Flying(None) => BoundStart::Flying {
                speed_mps: max_flying_speed_mps,
            },
        };
        // The heat limit assumes no trip; with trips allowed it is not a valid constraint.
        s.breaker_heat_limit = rules.max_breaker_trips == 0;
        s.breaker_heat_margin = rules.max_breaker_heat.min(1.0);
        s.rest_s = rules.rest_s;
        s
    }

    pub(super) fn validate(&self, track: &Track) -> Result<(), BoundError> {
        let bad =
            |field: &'static str, message: String| Err(BoundError::Setting { field, message });
        let h = self.grid_step_m;
        if !(h.is_finite() && h > 0.0 && h <= track.length_m) {
            return bad(
                "grid_step_m",
                format!("must be in (0, {}] m, got {h}", track.length_m),
            );
        }
        if track.length_m / h > 200_000.0 {
            return bad("grid_step_m", format!("{h} m gives too many segments"));
        }
        if self.attacks == 0 || self.attacks > 10 {
            return bad("attacks", format!("must be 1 to 10, got {}", self.attacks));
        }
        if !(0.0..=1.0).contains(&self.initial_soc) {
            return bad(
                "initial_soc",
                format!("must be in [0, 1], got {}", self.initial_soc),
            );
        }
        if !(self.soc_reserve >= 0.0 && self.soc_reserve < self.initial_soc) {
            return bad(
                "soc_reserve",
                format!(
                    "must be in [0, initial SOC {}), got {}",
                    self.initial_soc, self.soc_reserve
                ),
            );
        }
        if let Some(e) = self.energy_budget_j
            && !(e.is_finite() && e > 0.0)
        {
            return bad("energy_budget_j", format!("must be > 0, got {e}"));
        }
        if !(self.battery_current_cap_a.is_finite() && self.battery_current_cap_a > 0.0) {
            return bad(
                "battery_current_cap_a",
                format!("must be > 0, got {}", self.battery_current_cap_a),
            );
        }
        if !(self.sim_dt_s.is_finite() && self.sim_dt_s >= 0.0 && self.sim_dt_s <= 1.0) {
            return bad(
                "sim_dt_s",
                format!("must be in [0, 1] s, got {}", self.sim_dt_s),
            );
        }
        if !(self.soc_checkpoint_m.is_finite() && self.soc_checkpoint_m > 0.0) {
            return bad(
                "soc_checkpoint_m",
                format!("must be > 0, got {}", self.soc_checkpoint_m),
            );
        }
        if let BoundStart::Flying { speed_mps } = self.start
            && !(speed_mps.is_finite() && speed_mps >= 0.0)
        {
            return bad("start.speed_mps", format!("must be ≥ 0, got {speed_mps}"));
        }
        if !(self.breaker_heat_margin > 0.0 && self.breaker_heat_margin <= 1.0) {
            return bad(
                "breaker_heat_margin",
                format!("must be in (0, 1], got {}", self.breaker_heat_margin),
            );
        }
        if self.rest_s.is_nan() || self.rest_s < 0.0 {
            return bad("rest_s", format!("must be ≥ 0, got {}", self.rest_s));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be ≥ 1".into());
        }
        if self.lap_time_limit_s.is_nan() || self.lap_time_limit_s <= 0.0 {
            return bad(
                "lap_time_limit_s",
                format!("must be > 0, got {}", self.lap_time_limit_s),
            );
        }
        if self.solver_time_limit_s.is_nan() || self.solver_time_limit_s <= 0.0 {
            return bad(
                "solver_time_limit_s",
                format!("must be > 0, got {}", self.solver_time_limit_s),
            );
        }
        Ok(())
    }
}
