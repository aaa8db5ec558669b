//! Gear shifts happen at the thresholds with hysteresis and the minimum interval; the breaker's
//! heat in the simulator follows its two-node model and trips when the curve says; the
//! controller's limiters hold the breaker's heat and the terminal voltage.

mod common;

use evlap::model::breaker::TripAction;
use evlap::model::profile::Profile;
use evlap::sim::{LapStatus, run_lap};

#[test]
fn shifts_happen_at_the_thresholds() {
    for name in ["kv40-race.toml", "ene1-suzuka.toml"] {
        let sc = common::shipped(name);
        let run = run_lap(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &sc.car.params,
            &sc.strategy,
            &sc.start,
        );
        let tr = &run.trace;
        let rpm_per_mps = &sc.car.gears.rpm_per_mps;
        let (up, down) = (sc.file.shift.up_rpm, sc.file.shift.down_rpm);
        let mut last_shift = f64::NEG_INFINITY;
        let mut seen = (0, 0);
        for i in 1..tr.len() - 1 {
            let (g0, g1) = (tr.gear[i - 1] as usize - 1, tr.gear[i] as usize - 1);
            let rpm_old_gear = tr.speed_mps[i] * rpm_per_mps[g0];
            if g1 == g0 + 1 {
                assert!(rpm_old_gear > up, "{name}: upshift at {rpm_old_gear} rpm");
                seen.0 += 1;
            } else if g1 + 1 == g0 {
                assert!(
                    rpm_old_gear < down,
                    "{name}: downshift at {rpm_old_gear} rpm"
                );
                seen.1 += 1;
            } else {
                assert_eq!(g0, g1, "{name}: shifts move one gear at a time");
                // Between the thresholds nothing happens (hysteresis), once the interval has passed.
                if tr.time_s[i] - last_shift >= sc.file.shift.min_interval_s {
                    assert!(
                        !((g0 < 7 && rpm_old_gear > up) || (g0 > 0 && rpm_old_gear < down)),
                        "{name}: a shift was due at row {i} ({rpm_old_gear} rpm in gear {})",
                        g0 + 1
                    );
                }
                continue;
            }
            assert!(tr.time_s[i] - last_shift >= sc.file.shift.min_interval_s - 1e-9);
            last_shift = tr.time_s[i];
        }
        assert_eq!(seen.0 + seen.1, run.summary.shifts as usize);
        assert!(seen.0 > 0 && seen.1 > 0, "{name}: {seen:?}");
    }
}

/// Integrates the breaker's ODEs independently (RK4, 20 sub-steps per trace step) over the
/// trace's battery current.
fn replay_heat(sc: &evlap::io::Scenario, tr: &evlap::sim::Trace) -> Vec<f64> {
    let b = &sc.car.breaker;
    let (mut f, mut s) = (0.0f64, 0.0f64);
    let mut out = vec![0.0];
    for i in 0..tr.len() - 1 {
        let k2 = (tr.battery_current_a[i] / b.rated_current_a).powi(2);
        let h = (tr.time_s[i + 1] - tr.time_s[i]) / 20.0;
        let df = |f: f64| (b.fast_share * k2 - f) / b.fast_time_constant_s;
        let ds = |s: f64| ((1.0 - b.fast_share) * k2 - s) / b.slow_time_constant_s;
        for _ in 0..20 {
            let (a1, a2) = (df(f), df(f + 0.5 * h * df(f)));
            let k3 = df(f + 0.5 * h * a2);
            let k4 = df(f + h * k3);
            f += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * k3 + k4);
            let (b1, b2) = (ds(s), ds(s + 0.5 * h * ds(s)));
            let b3 = ds(s + 0.5 * h * b2);
            let b4 = ds(s + h * b3);
            s += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        }
        out.push((f + s) / b.trip_threshold());
    }
    out
}

#[test]
fn breaker_heat_follows_its_model_and_trips_on_overload() {
    let mut sc = common::shipped("kv40-race.toml");
    // The bare breaker: without the controller's limiters.
    sc.car.controller.breaker_heat_limit = None;
    sc.car.controller.undervoltage_limit_v = None;
    // A driver who holds 9 A (1.8× the rating) through the whole lap.
    let mut strategy = sc.strategy.clone();
    strategy.battery_current_cap_a = Some(Profile::Constant(9.0));
    strategy.target_speed_mps = Profile::Constant(80.0 / 3.6);
    let run = run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy,
        &sc.start,
    );
    assert_eq!(run.summary.status, LapStatus::BreakerTripped);
    assert_eq!(run.summary.breaker_trips, 1);
    let tr = &run.trace;
    let replay = replay_heat(&sc, tr);
    for (i, (h, r)) in tr.breaker_heat.iter().zip(&replay).enumerate() {
        assert!((h - r).abs() < 1e-9, "row {i}");
    }
    // It trips when the heat reaches 1, not before; and no sooner than the cold-start curve at
    // the largest current drawn allows.
    let trip_t = run.summary.lap_time_s;
    assert!(tr.breaker_heat[..tr.len() - 1].iter().all(|&h| h < 1.0));
    assert!(*tr.breaker_heat.last().unwrap() >= 1.0);
    let fastest = sc
        .car
        .breaker
        .cold_trip_time_s(run.summary.max_battery_current_a);
    eprintln!(
        "tripped after {trip_t:.2} s; cold curve at {:.2} A: {fastest:.2} s",
        run.summary.max_battery_current_a
    );
    assert!(trip_t >= fastest - sc.sim.dt_s);

    // At the ultimate trip current (1.2×) it never trips, and with `coast` a trip lets the lap go on.
    strategy.battery_current_cap_a = Some(Profile::Constant(6.0));
    let run = run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy,
        &sc.start,
    );
    assert_eq!(run.summary.breaker_trips, 0);
    // 8 A, 1.6×: trips after ~30 s, resets once cooled, trips again.
    sc.car.breaker.on_trip = TripAction::Reset;
    strategy.battery_current_cap_a = Some(Profile::Constant(8.0));
    let run = run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &strategy,
        &sc.start,
    );
    eprintln!(
        "with reset: {:?}, {} trips, {:.1} s",
        run.summary.status, run.summary.breaker_trips, run.summary.lap_time_s
    );
    // The attack goes on through trips (it may still stall if one opens on a climb).
    assert!(run.summary.breaker_trips >= 2);
    assert_ne!(run.summary.status, LapStatus::BreakerTripped);
    assert!(run.summary.lap_time_s > 2.0 * trip_t);
}

#[test]
fn the_controllers_limiters_hold_the_breaker_heat_and_the_terminal_voltage() {
    let mut sc = common::shipped("kv40-race.toml");
    let mut strategy = sc.strategy.clone();
    strategy.battery_current_cap_a = Some(Profile::Constant(9.0));
    strategy.target_speed_mps = Profile::Constant(80.0 / 3.6);
    let lap = |sc: &evlap::io::Scenario, start: &evlap::sim::LapStart| {
        run_lap(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &sc.car.params,
            &strategy,
            start,
        )
    };
    // 9 A (cut back at the shipped 40.2 V) trips the bare breaker; the I²t limiter at 80 % holds
    // the heat there (it binds) and the lap finishes, its heat still the model's.
    sc.car.controller.undervoltage_limit_v = Some(40.2);
    sc.car.controller.breaker_heat_limit = None;
    assert_eq!(
        lap(&sc, &sc.start).summary.status,
        LapStatus::BreakerTripped
    );
    sc.car.controller.breaker_heat_limit = Some(0.8);
    let run = lap(&sc, &sc.start);
    assert_eq!(run.summary.status, LapStatus::Finished);
    assert_eq!(run.summary.breaker_trips, 0);
    let h = run.summary.max_breaker_heat;
    assert!(h <= 0.8 + 1e-12 && h > 0.8 - 1e-9, "max heat {h}");
    let replay = replay_heat(&sc, &run.trace);
    for (i, (h, r)) in run.trace.breaker_heat.iter().zip(&replay).enumerate() {
        assert!((h - r).abs() < 1e-9, "row {i}");
    }

    // From 45 % charge the pack gives about 7.3 A above the 40 V cut-off: 9 A ends the lap at
    // once; the cutback at 40.5 V holds the terminal voltage there and the lap finishes.
    let low = evlap::sim::LapStart {
        soc: 0.45,
        ..sc.start
    };
    sc.car.controller.breaker_heat_limit = Some(0.9);
    sc.car.controller.undervoltage_limit_v = None;
    let run = lap(&sc, &low);
    assert_eq!(run.summary.status, LapStatus::BatteryCutoff);
    sc.car.controller.undervoltage_limit_v = Some(40.5);
    let run = lap(&sc, &low);
    assert_eq!(run.summary.status, LapStatus::Finished);
    let v = run.summary.min_battery_voltage_v;
    assert!((40.5 - 1e-9..40.5 + 1e-6).contains(&v), "min voltage {v}");
    assert!(run.summary.max_breaker_heat <= 0.9 + 1e-12);
}
