//! Monte Carlo assessment of a plan on the car's uncertainty, and the robust objective.
//!
//! A plan is raced on `N` sampled cars (one batch lane each, [`crate::sim::monte_carlo`]);
//! sample `i` of seed `s` is the car drawn from the stream `(s, i)` alone, so the result is the
//! same on any number of threads and a larger run extends a smaller one. Reported: the
//! probability that the race counts with its Wilson 95 % interval, the failure modes, the time
//! quantiles of the races that count, and what drives failure (the failure rate by decile of
//! each sampled parameter; parameters ranked by the spread of that rate).

use std::collections::BTreeMap;

use super::objective::race_cost;
use super::strategy::RaceStrategy;
use crate::model::Car;
use crate::model::track::Track;
use crate::model::uncertainty::{CarSample, SampledCar, Uncertainty};
use crate::sim::Kernel;
use crate::sim::batch::{BatchError, Knots, LaneValues, StrategyBatch};
use crate::sim::monte_carlo::{SampledRace, physical_rules, run_sampled_races};
use crate::sim::race::{RaceRules, Violation};

/// The first sample index of the out-of-sample stream: cars a robust search never saw.
pub const OUT_OF_SAMPLE_INDEX: u64 = 1 << 40;

/// Cars each plan is assessed on out of sample after a robust search.
pub const OUT_OF_SAMPLE_CARS: usize = 2000;

/// Cars raced per batch by [`assess`]'s callers (`evlap assess`, the robust search, Python).
pub const ASSESS_CHUNK_CARS: usize = 1000;

/// The speed and cap scales of the deterministic optimum that seed the robust search (the
/// optimum itself, then a little slower and gentler on the breaker).
pub const ROBUST_SEED_SCALES: [(f64, f64); 4] =
    [(1.0, 1.0), (1.0, 0.95), (0.98, 0.9), (0.97, 0.85)];

/// The robust search's seeds in `space`: the deterministic optimum `det` with its speeds and
/// caps scaled in every attack by each of [`ROBUST_SEED_SCALES`].
pub fn robust_seeds(space: &super::strategy::StrategySpace, det: &RaceStrategy) -> Vec<Vec<f64>> {
    ROBUST_SEED_SCALES
        .iter()
        .map(|&(speed, cap)| {
            let mut s = det.clone();
            for a in &mut s.attacks {
                a.speed_scale *= speed;
                a.cap_scale *= cap;
            }
            space.encode(&s)
        })
        .collect()
}

/// `count` sampled cars of the stream `seed`, from index `first`.
pub fn sample_cars(
    u: &Uncertainty,
    car: &Car,
    rules: &RaceRules,
    seed: u64,
    first: u64,
    count: usize,
) -> (Vec<CarSample>, Vec<SampledCar>) {
    let cells = car.battery.cells_in_series;
    let samples: Vec<CarSample> = (0..count as u64)
        .map(|i| u.sample(seed, first + i, cells, rules.attacks))
        .collect();
    let cars = samples
        .iter()
        .map(|s| s.car(u, car, rules.initial_soc))
        .collect();
    (samples, cars)
}

/// One strategy batch per attack holding `strategy` once, for `lanes` lanes.
pub fn replicate(
    strategy: &RaceStrategy,
    gears: usize,
    attacks: usize,
    lanes: usize,
) -> Result<Vec<StrategyBatch>, BatchError> {
    let target = Knots::new("target", strategy.target.distance_m.clone())?;
    let cap = match &strategy.current_cap {
        None => None,
        Some(c) => Some(Knots::new("cap", c.distance_m.clone())?),
    };
    (0..attacks)
        .map(|a| {
            // The plan of attack `a` (the last plan for attacks beyond), with its own sections
            // if it has them.
            let plan = a.min(strategy.attacks.len() - 1);
            let shift = strategy.attack_shift(plan);
            let rules = shift.section_rules();
            let mut b =
                StrategyBatch::new(gears, target.clone(), cap.clone(), shift.section_spans());
            b.push(&LaneValues {
                target_mps: &strategy.attack_target_mps(plan),
                cap_a: &strategy.attack_cap_a(plan),
                up_rpm: &strategy.shift.base.up_rpm,
                down_rpm: &strategy.shift.base.down_rpm,
                rules: &rules,
            })?;
            Ok(b.repeated(lanes))
        })
        .collect()
}

/// How a sampled race ended: `counts`, or its failure mode (`attack2_breaker_tripped`,
/// `soc_reserve`, …).
pub fn failure_mode(r: &SampledRace) -> String {
    match &r.outcome.violation {
        None => "counts".into(),
        Some(Violation::Unfinished { attack, status, .. }) => {
            format!("attack{}_{}", attack + 1, status.as_str())
        }
        Some(Violation::SocBelowReserve { .. }) => "soc_reserve".into(),
        Some(Violation::TooManyTrips { .. }) => "breaker_trips".into(),
        Some(Violation::OverEnergyBudget { .. }) => "energy_budget".into(),
        Some(Violation::BreakerTooHot { .. }) => "breaker_heat".into(),
    }
}

/// The Wilson score interval of `x` successes in `n` trials at `z` standard deviations.
pub fn wilson_interval(x: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (x, n) = (x as f64, n as f64);
    let p = x / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The `q` quantile of sorted `xs` (linear between order statistics); NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, t) = (h.floor() as usize, h - h.floor());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + t * (sorted[j] - sorted[i])
}

/// P5, P50 and P95, s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TimeQuantiles {
    /// 5 %.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95 %.
    pub p95: f64,
}

/// What drives failure: one sampled parameter.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Driver {
    /// Its column in samples.csv.
    pub parameter: String,
    /// Failure rate in each decile of its value, lowest values first.
    pub decile_failure_rate: Vec<f64>,
    /// The value at each decile's upper edge.
    pub decile_upper_value: Vec<f64>,
    /// Largest minus smallest decile failure rate (the ranking key).
    pub spread: f64,
    /// `high` if failures rise with the value, `low` if they rise as it falls.
    pub fails_when: &'static str,
}

/// The assessment of a plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Assessment {
    /// Cars raced.
    pub samples: usize,
    /// Seed of the car stream.
    pub seed: u64,
    /// First sample index.
    pub first_index: u64,
    /// Races that count.
    pub counted: usize,
    /// Share of races that count.
    pub p_count: f64,
    /// Wilson 95 % interval of `p_count`.
    pub p_count_ci: [f64; 2],
    /// Races that do not count, by failure mode.
    pub failure_modes: BTreeMap<String, usize>,
    /// Race-time quantiles of the races that count, s.
    pub time_quantiles_s: TimeQuantiles,
    /// Races whose real breaker stayed within the planning margin.
    pub inside_margin: usize,
    /// Races whose real breaker went beyond the planning margin.
    pub outside_margin: usize,
    /// Races that counted although their breaker went beyond the margin.
    pub counted_outside_margin: usize,
    /// The planning margin, fraction of the trip heat.
    pub margin: f64,
    /// Sampled parameters ranked by how strongly they drive failure.
    pub drivers: Vec<Driver>,
    /// Simulator steps run.
    pub steps: u64,
}

/// One sample's row for samples.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleRow {
    /// Sample index in the stream.
    pub index: u64,
    /// The sampled values, in [`Uncertainty::column_names`] order.
    pub values: Vec<f64>,
    /// The race.
    pub race: SampledRace,
}

/// Races `strategy` on `count` cars of stream `seed` from index `first`, `chunk` cars per batch
/// (`progress(done)` after each). Returns the assessment and one row per sample.
#[allow(clippy::too_many_arguments)]
pub fn assess(
    car: &Car,
    track: &Track,
    kernel: &Kernel,
    rules: &RaceRules,
    u: &Uncertainty,
    strategy: &RaceStrategy,
    seed: u64,
    first: u64,
    count: usize,
    chunk: usize,
    progress: &dyn Fn(usize),
) -> Result<(Assessment, Vec<SampleRow>), BatchError> {
    let mut rows = Vec::with_capacity(count);
    let mut steps = 0;
    let chunk = chunk.max(1);
    let mut done = 0;
    while done < count {
        let n = chunk.min(count - done);
        let start = first + done as u64;
        let (samples, cars) = sample_cars(u, car, rules, seed, start, n);
        let batches = replicate(strategy, car.drivetrain.gears(), rules.attacks, n)?;
        let refs: Vec<&StrategyBatch> = batches.iter().collect();
        let (races, s) = run_sampled_races(car, track, kernel, &cars, &refs, rules);
        steps += s;
        for (i, (sample, race)) in samples.iter().zip(races).enumerate() {
            rows.push(SampleRow {
                index: start + i as u64,
                values: sample.columns(u),
                race,
            });
        }
        done += n;
        progress(done);
    }
    Ok((summarise(u, rules, seed, first, &rows, steps), rows))
}

/// The statistics of a set of sampled races.
pub fn summarise(
    u: &Uncertainty,
    rules: &RaceRules,
    seed: u64,
    first: u64,
    rows: &[SampleRow],
    steps: u64,
) -> Assessment {
    let n = rows.len();
    let fails: Vec<bool> = rows.iter().map(|r| !r.race.outcome.feasible()).collect();
    let counted = fails.iter().filter(|f| !**f).count();
    let mut failure_modes = BTreeMap::new();
    for r in rows.iter().filter(|r| !r.race.outcome.feasible()) {
        *failure_modes.entry(failure_mode(&r.race)).or_insert(0) += 1;
    }
    let mut times: Vec<f64> = rows
        .iter()
        .filter(|r| r.race.outcome.feasible())
        .map(|r| r.race.outcome.total_time_s)
        .collect();
    times.sort_by(f64::total_cmp);
    let (lo, hi) = wilson_interval(counted, n, 1.959_963_984_540_054);
    let inside_margin = rows.iter().filter(|r| r.race.inside_margin).count();
    let counted_outside_margin = rows
        .iter()
        .filter(|r| !r.race.inside_margin && r.race.outcome.feasible())
        .count();
    let names = u.column_names(rules.attacks);
    let mut drivers: Vec<Driver> = names
        .iter()
        .enumerate()
        .filter_map(|(c, name)| {
            let values: Vec<f64> = rows.iter().map(|r| r.values[c]).collect();
            decile_driver(name, &values, &fails)
        })
        .collect();
    drivers.sort_by(|a, b| b.spread.total_cmp(&a.spread));
    Assessment {
        samples: n,
        seed,
        first_index: first,
        counted,
        p_count: if n > 0 {
            counted as f64 / n as f64
        } else {
            0.0
        },
        p_count_ci: [lo, hi],
        failure_modes,
        time_quantiles_s: TimeQuantiles {
            p5: quantile(&times, 0.05),
            p50: quantile(&times, 0.5),
            p95: quantile(&times, 0.95),
        },
        inside_margin,
        outside_margin: n - inside_margin,
        counted_outside_margin,
        margin: rules.max_breaker_heat,
        drivers,
        steps,
    }
}

/// The failure rate by decile of `values` (`None` for a constant column or under 10 samples).
fn decile_driver(name: &str, values: &[f64], fails: &[bool]) -> Option<Driver> {
    let n = values.len();
    if n < 10 {
        return None;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    if values[order[0]] == values[order[n - 1]] {
        return None;
    }
    let mut rate = Vec::with_capacity(10);
    let mut upper = Vec::with_capacity(10);
    for d in 0..10 {
        let (a, b) = (d * n / 10, (d + 1) * n / 10);
        let f = order[a..b].iter().filter(|&&i| fails[i]).count();
        rate.push(f as f64 / (b - a).max(1) as f64);
        upper.push(values[order[b - 1]]);
    }
    let max = rate.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = rate.iter().copied().fold(f64::INFINITY, f64::min);
    let fails_when = if rate[9] >= rate[0] { "high" } else { "low" };
    Some(Driver {
        parameter: name.to_string(),
        decile_failure_rate: rate,
        decile_upper_value: upper,
        spread: max - min,
        fails_when,
    })
}

/// The robust cost of one candidate from its races on the common cars: the `finish_prob`
/// quantile of the per-car race costs ([`race_cost`] under the physical rules). While at least
/// that share of races counts, this is a high quantile of the race time of the races that
/// count; below it, the quantile falls on a race that does not count and carries its penalty.
pub fn robust_cost(races: &[SampledRace], rules: &RaceRules, lap_m: f64, finish_prob: f64) -> f64 {
    let judge = physical_rules(rules);
    let mut costs: Vec<f64> = races
        .iter()
        .map(|r| race_cost(&r.outcome, &judge, lap_m))
        .collect();
    costs.sort_by(f64::total_cmp);
    // The smallest cost that at least `finish_prob` of the cars achieve (an order statistic,
    // so that a candidate's cost is one of its races' costs).
    let k = ((finish_prob * costs.len() as f64).ceil() as usize).clamp(1, costs.len().max(1));
    costs.get(k - 1).copied().unwrap_or(f64::INFINITY)
}

/// The robust objective: every candidate raced on the same sampled cars (common random numbers).
#[derive(Debug, Clone, PartialEq)]
pub struct Robust {
    /// The cars every candidate meets.
    pub cars: Vec<SampledCar>,
    /// The share of races that must count.
    pub finish_prob: f64,
}

impl Robust {
    /// The robust costs of a population whose strategies are `batches` (one row per candidate),
    /// each with the race at its cost's quantile (it counts exactly when at least
    /// `finish_prob` of the candidate's races count); and the steps simulated.
    pub fn evaluate(
        &self,
        p: &super::objective::RaceProblem,
        batches: Vec<StrategyBatch>,
    ) -> (Vec<(f64, crate::sim::race::RaceOutcome)>, u64) {
        let k = self.cars.len().max(1);
        let batches: Vec<StrategyBatch> = batches.into_iter().map(|b| b.repeated(k)).collect();
        let refs: Vec<&StrategyBatch> = batches.iter().collect();
        let (races, steps) =
            run_sampled_races(p.car, p.track, &p.kernel, &self.cars, &refs, &p.rules);
        let lap = p.track.length_m;
        let judge = physical_rules(&p.rules);
        let scored = races
            .chunks(k)
            .map(|rs| {
                let cost = robust_cost(rs, &p.rules, lap, self.finish_prob);
                let at = rs
                    .iter()
                    .find(|r| race_cost(&r.outcome, &judge, lap) == cost)
                    .unwrap_or(&rs[0]);
                (cost, at.outcome.clone())
            })
            .collect();
        (scored, steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_a_published_value() {
        // Wilson (1927) / Newcombe (1998) example: 81 of 263, 95 %: 0.2553–0.3662.
        let (lo, hi) = wilson_interval(81, 263, 1.959_963_984_540_054);
        assert!(
            (lo - 0.2553).abs() < 5e-5 && (hi - 0.3662).abs() < 5e-5,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_interval(10, 10, 1.96);
        assert!(hi == 1.0 && lo > 0.69 && lo < 0.73);
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&xs, 0.5), 3.0);
        assert_eq!(quantile(&xs, 0.0), 1.0);
        assert_eq!(quantile(&xs, 1.0), 5.0);
        assert!((quantile(&xs, 0.95) - 4.8).abs() < 1e-12);
    }

    #[test]
    fn deciles_find_the_parameter_that_drives_failure() {
        let values: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        let fails: Vec<bool> = (0..1000).map(|i| i < 100).collect();
        let d = decile_driver("x", &values, &fails).unwrap();
        assert_eq!(d.decile_failure_rate[0], 1.0);
        assert_eq!(d.decile_failure_rate[9], 0.0);
        assert_eq!(d.fails_when, "low");
        assert_eq!(d.spread, 1.0);
    }
}
