//! The dynamic programme's strategies as seeds of the search (docs/dp.md).

use super::export::{ExportSettings, to_strategy};
use super::rules::{ShiftRules, solve_lap_with_rules};
use super::{DpError, DpSettings};
use crate::model::Car;
use crate::model::shift::ThresholdShift;
use crate::model::track::Track;
use crate::opt::strategy::RaceStrategy;

/// Scales of the DP's current cap that seed the search: the DP solves one attack at the full
/// cap; a race of several attacks on one charge and one breaker may need less.
pub const SEED_CAP_FACTORS: [f64; 3] = [1.0, 0.9, 0.8];

/// The seed grid: 5 m stages, 0.2 m/s, 10 current levels, two SOC passes (a seed need not be
/// exact; on kv40-race a few seconds of solve).
pub fn seed_settings(car: &Car, soc_start: f64, dt_s: f64) -> DpSettings {
    let mut s = DpSettings::new(car, soc_start, dt_s);
    s.stage_m = 5.0;
    s.speed_step_mps = 0.2;
    s.levels = 10;
    s.max_iterations = 2;
    s
}

/// The DP with the car's shift rules on one standing attack from `soc_start`, exported as
/// strategies for `attacks` attacks with `base`'s thresholds (the search's spaces read the
/// thresholds and resample the target and cap profiles at their knots), one per cap scale of
/// [`SEED_CAP_FACTORS`].
pub fn dp_seeds(
    car: &Car,
    track: &Track,
    base: &ThresholdShift,
    attacks: usize,
    soc_start: f64,
    dt_s: f64,
) -> Result<Vec<RaceStrategy>, DpError> {
    let s = seed_settings(car, soc_start, dt_s);
    let sol = solve_lap_with_rules(car, track, &s, &ShiftRules::from_timing(&car.shift_timing))?;
    let strategy = to_strategy(
        &sol.solution,
        track.length_m,
        base,
        attacks,
        &ExportSettings::default(),
    );
    Ok(SEED_CAP_FACTORS
        .iter()
        .map(|&f| {
            let mut st = strategy.clone();
            if let Some(c) = st.current_cap.as_mut() {
                c.values.iter_mut().for_each(|v| *v *= f);
            }
            st
        })
        .collect())
}

/// The race DP's seeds: the race DP ([`super::race`]) on the seed grid with the car's shift
/// rules and its price search (at most [`RACE_SEED_TRIALS`] trials) at the cap `cap_a` (the
/// search space's largest), its best strategy as one strategy file (every attack its own
/// target, caps and gear sections: it races the race DP's race), followed by [`dp_seeds`]'
/// one-attack strategies. Without a trial whose race counts, only [`dp_seeds`].
pub fn race_dp_seeds(
    car: &Car,
    track: &Track,
    kernel: &crate::sim::step::Kernel,
    race: &crate::sim::race::RaceRules,
    base: &ThresholdShift,
    cap_a: f64,
    dt_s: f64,
) -> Result<Vec<RaceStrategy>, DpError> {
    use super::race::{PriceSearch, RaceDp, RaceDpSettings};
    let mut dp = seed_settings(car, race.initial_soc, dt_s);
    dp.cap_a = cap_a;
    let settings = RaceDpSettings {
        dp,
        shift_rules: Some(ShiftRules::from_timing(&car.shift_timing)),
        export: ExportSettings::default(),
        search: PriceSearch {
            max_trials: RACE_SEED_TRIALS,
            ..PriceSearch::default()
        },
    };
    let found = RaceDp {
        car,
        track,
        kernel,
        race,
        base,
        settings: &settings,
    }
    .search(&|_, _| {});
    let mut seeds: Vec<RaceStrategy> = found.best.into_iter().map(|t| t.strategy).collect();
    seeds.extend(dp_seeds(
        car,
        track,
        base,
        race.attacks,
        race.initial_soc,
        dt_s,
    )?);
    Ok(seeds)
}

/// Trials of the race DP's price search for the seeds (on kv40's seed grid with the shift rules
/// about 5 s of CPU each): the command's default search, which found kv40-race's 1321.96 s.
pub const RACE_SEED_TRIALS: usize = 24;
