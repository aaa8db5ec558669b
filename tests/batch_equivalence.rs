//! The batch simulator agrees with the scalar reference simulator, lane by lane, bitwise, on
//! every instruction set this CPU has (the SIMD kernels and the scalar fallback).

mod common;

use evlap::model::breaker::BreakerState;
use evlap::model::plant::Plant;
use evlap::model::shift::SectionRule;
use evlap::model::vehicle::VehicleParams;
use evlap::sim::batch::{
    Isa, Knots, LaneValues, ParamBatch, StateBatch, StrategyBatch, run_batch, run_batch_on,
};
use evlap::sim::{LapStart, run_lap};
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Candidate {
    target_kmh: Vec<f64>,
    cap_a: Vec<f64>,
    up_rpm: Vec<f64>,
    down_rpm: Vec<f64>,
    rules: Vec<SectionRule>,
    params: VehicleParams,
    start: LapStart,
}

const TARGET_KNOTS: usize = 12;
const CAP_KNOTS: usize = 7;

fn candidate() -> impl Strategy<Value = Candidate> {
    (
        prop::collection::vec(15.0..85.0f64, TARGET_KNOTS),
        prop::collection::vec(2.0..9.0f64, CAP_KNOTS),
        prop::collection::vec((1800.0..3900.0f64, 300.0..1500.0f64), 8),
        prop::collection::vec((1800.0..4000.0f64, 400.0..1400.0f64, 0usize..8), 2),
        (60.0..120.0f64, 0.002..0.03f64, 0.03..0.35f64, 1.6..2.1f64),
        (
            0.6..1.0f64,
            0.0..0.8f64,
            0.0..0.5f64,
            prop::bool::ANY,
            0.0..15.0f64,
        ),
    )
        .prop_map(
            |(t, c, th, sec, (m, crr, cda, cap), (soc, f, s, flying, v0))| Candidate {
                target_kmh: t,
                cap_a: c,
                up_rpm: th.iter().map(|x| x.0).collect(),
                down_rpm: th.iter().map(|x| x.0 - x.1).collect(),
                rules: sec
                    .iter()
                    .map(|&(up, gap, g)| SectionRule {
                        up_rpm: up,
                        down_rpm: up - 400.0 - gap,
                        max_gear: g,
                    })
                    .collect(),
                params: VehicleParams {
                    mass_kg: m,
                    rolling_resistance: crr,
                    drag_area_m2: cda,
                    cell_capacity_ah: cap,
                },
                start: LapStart {
                    soc,
                    breaker: BreakerState { fast: f, slow: s },
                    speed_mps: if flying { v0 } else { 0.0 },
                },
            },
        )
}

/// The population of `cands` on kv40's race track: strategies and parameters.
fn population(cands: &[Candidate], lap: f64) -> (StrategyBatch, ParamBatch) {
    let tk: Vec<f64> = (0..TARGET_KNOTS)
        .map(|i| lap * i as f64 / (TARGET_KNOTS - 1) as f64)
        .collect();
    let ck: Vec<f64> = (0..CAP_KNOTS)
        .map(|i| lap * i as f64 / (CAP_KNOTS - 1) as f64)
        .collect();
    let mut strategies = StrategyBatch::new(
        8,
        Knots::new("target", tk).unwrap(),
        Some(Knots::new("cap", ck).unwrap()),
        vec![(1200.0, 1550.0), (2700.0, 3000.0)],
    );
    let mut params = ParamBatch::default();
    for c in cands {
        let t: Vec<f64> = c.target_kmh.iter().map(|k| k / 3.6).collect();
        strategies
            .push(&LaneValues {
                target_mps: &t,
                cap_a: &c.cap_a,
                up_rpm: &c.up_rpm,
                down_rpm: &c.down_rpm,
                rules: &c.rules,
            })
            .unwrap();
        params.push(&c.params);
    }
    (strategies, params)
}

/// A sampled car: (trip multiple, fast time constant, resistance scale, wind east, wind north,
/// speed offset, reaction delay); a zero wind, a scale of 1 and no delay take the nominal paths.
fn plant() -> impl Strategy<Value = (f64, f64, f64, f64, f64, f64, f64)> {
    (
        1.1..1.3f64,
        15.0..25.0f64,
        prop_oneof![Just(1.0), 0.8..1.2f64],
        prop_oneof![Just(0.0), -4.0..4.0f64],
        -4.0..4.0f64,
        -0.05..0.05f64,
        prop_oneof![Just(0.0), 0.0..0.6f64],
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]
    #[test]
    fn every_lane_equals_the_scalar_lap(cands in prop::collection::vec(candidate(), 1..70)) {
        let sc = common::shipped("kv40-race.toml");
        let (strategies, params) = population(&cands, sc.track.length_m);
        let scalar: Vec<_> = cands
            .iter()
            .enumerate()
            .map(|(i, c)| {
                run_lap(&sc.car, &sc.track, &sc.kernel(), &c.params, &strategies.to_strategy(i), &c.start)
            })
            .collect();
        for isa in Isa::all_available() {
            let mut state = StateBatch::start(&sc.car, &strategies, |i| cands[i].start);
            run_batch_on(isa, &sc.car, &sc.track, &sc.kernel(), &strategies, &params, &mut state);
            for (i, lap) in scalar.iter().enumerate() {
                // Bitwise: the same step function on the same inputs.
                prop_assert_eq!(state.summary(i), lap.summary, "{:?}, lane {}", isa, i);
                prop_assert_eq!(state.breaker(i), lap.end.breaker, "{:?}, lane {}", isa, i);
            }
        }
    }

    /// Sampled cars (the robust lanes: their own breaker, cells, wind, driver) give the same bits
    /// on every instruction set as on the scalar path.
    #[test]
    fn sampled_cars_agree_on_every_instruction_set(
        cands in prop::collection::vec((candidate(), plant()), 1..40),
    ) {
        let sc = common::shipped("kv40-race.toml");
        let (c, plants): (Vec<Candidate>, Vec<_>) = cands.into_iter().unzip();
        let (strategies, mut params) = population(&c, sc.track.length_m);
        params.plant = plants
            .iter()
            .map(|&(trip, tau, scale, east, north, offset, delay)| Plant {
                breaker: evlap::model::breaker::Breaker {
                    ultimate_trip_multiple: trip,
                    fast_time_constant_s: tau,
                    ..sc.car.breaker
                },
                cell_resistance_scale: scale,
                wind_east_mps: east,
                wind_north_mps: north,
                driver_speed_offset: offset,
                reaction_delay_s: delay,
            })
            .collect();
        let run = |isa| {
            let mut state = StateBatch::start(&sc.car, &strategies, |i| c[i].start);
            let steps = run_batch_on(isa, &sc.car, &sc.track, &sc.kernel(), &strategies, &params, &mut state);
            (steps, state)
        };
        let (steps, reference) = run(Isa::Scalar);
        for isa in Isa::all_available() {
            let (s, state) = run(isa);
            prop_assert_eq!(s, steps, "{:?}", isa);
            prop_assert_eq!(&state, &reference, "{:?}", isa);
        }
    }
}

#[test]
fn finished_lanes_keep_their_state_when_run_again() {
    let sc = common::shipped("kv40-race.toml");
    let lap = sc.track.length_m;
    let mut strategies = StrategyBatch::new(
        8,
        Knots::new("target", vec![0.0, lap]).unwrap(),
        None,
        vec![],
    );
    for v in [30.0, 50.0] {
        let t = [v / 3.6, v / 3.6];
        let (up, down) = ([3000.0; 8], [1500.0; 8]);
        strategies
            .push(&LaneValues {
                target_mps: &t,
                cap_a: &[],
                up_rpm: &up,
                down_rpm: &down,
                rules: &[],
            })
            .unwrap();
    }
    let params = ParamBatch::uniform(&sc.car.params, 2);
    let mut state = StateBatch::start(&sc.car, &strategies, |_| sc.start);
    let steps = run_batch(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &strategies,
        &params,
        &mut state,
    );
    assert!(steps > 10_000);
    let before = state.summaries();
    assert_eq!(
        run_batch(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &strategies,
            &params,
            &mut state
        ),
        0
    );
    assert_eq!(state.summaries(), before);
    // the constant-target lane equals the scenario's constant-target scalar lap
    let scalar = run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &sc.strategy_at_kmh(50.0),
        &sc.start,
    );
    assert_eq!(before[1], scalar.summary);
}

/// Inputs that validation refuses, fed to the kernel directly: a non-finite state ends the lap
/// as `numerical_failure` on both paths alike, with nothing non-finite in the summary or the
/// trace; a pack run flat stops at SOC 0 with the cut-off.
#[test]
fn non_finite_states_end_the_lap_on_both_paths() {
    let sc = common::shipped("kv40-race.toml");
    let lap = sc.track.length_m;
    let mut strategies = StrategyBatch::new(
        8,
        Knots::new("target", vec![0.0, lap]).unwrap(),
        None,
        vec![],
    );
    let t = [50.0 / 3.6, 50.0 / 3.6];
    let (up, down) = ([3000.0; 8], [1500.0; 8]);
    let cases = [
        (0.0, 1.0, evlap::sim::LapStatus::NumericalFailure),
        (f64::NAN, 1.0, evlap::sim::LapStatus::NumericalFailure),
        (85.0, 0.001, evlap::sim::LapStatus::BatteryCutoff),
    ];
    let mut params = ParamBatch::default();
    for &(mass_kg, _, _) in &cases {
        strategies
            .push(&LaneValues {
                target_mps: &t,
                cap_a: &[],
                up_rpm: &up,
                down_rpm: &down,
                rules: &[],
            })
            .unwrap();
        params.push(&VehicleParams {
            mass_kg,
            ..sc.car.params
        });
    }
    let starts: Vec<LapStart> = cases
        .iter()
        .map(|&(_, soc, _)| LapStart { soc, ..sc.start })
        .collect();
    let mut state = StateBatch::start(&sc.car, &strategies, |i| starts[i]);
    run_batch(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &strategies,
        &params,
        &mut state,
    );
    for (i, &(mass_kg, _, status)) in cases.iter().enumerate() {
        let p = VehicleParams {
            mass_kg,
            ..sc.car.params
        };
        let scalar = run_lap(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &p,
            &strategies.to_strategy(i),
            &starts[i],
        );
        let s = scalar.summary;
        assert_eq!(s.status, status, "lane {i}");
        assert_eq!(state.summary(i).status, status, "batch lane {i}");
        for v in [
            s.lap_time_s,
            s.distance_m,
            s.energy_wh,
            s.soc_end,
            s.max_breaker_heat,
            s.min_battery_voltage_v,
            s.end_speed_mps,
        ] {
            assert!(v.is_finite(), "lane {i}: {s:?}");
        }
        assert!(s.soc_end >= 0.0, "lane {i}: {s:?}");
        let csv = evlap::io::results::trace_csv(&scalar.trace).unwrap();
        assert!(
            !csv.contains("NaN") && !csv.contains("inf"),
            "lane {i}: the trace holds a non-finite value"
        );
    }
}
