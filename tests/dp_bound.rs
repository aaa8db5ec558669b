//! The battery-aware lower bound (`evlap::opt::dp::bound`): below every simulated race, a closed
//! form on the flat, and refinement bringing it and the dynamic programme's value together.

mod common;

use evlap::model::Car;
use evlap::model::profile::Profile;
use evlap::model::track::Track;
use evlap::opt::bound::{BoundSettings, BoundStart};
use evlap::opt::dp::bound::{BatteryBound, BatteryBoundSettings, battery_bound};
use evlap::opt::dp::export::{ExportSettings, to_strategy};
use evlap::opt::dp::seed::seed_settings;
use evlap::opt::dp::{DpSettings, solve_lap};
use evlap::sim::Kernel;
use evlap::sim::race::run_race;

/// Coarse settings for the tests (a few ceilings, a coarse table).
fn coarse() -> BatteryBoundSettings {
    BatteryBoundSettings {
        checkpoint_m: 100.0,
        trials: 12,
        rounds: 2,
        speed_step_mps: 0.1,
        soc_step: 0.005,
        known_bound_s: 0.0,
    }
}

/// One standing lap at a 5 A cap, from SOC 1, for `car`.
fn lap(car: &Car, grid_m: f64) -> BoundSettings {
    let mut s = BoundSettings::new(car, 1.0);
    s.battery_current_cap_a = 5.0;
    s.grid_step_m = grid_m;
    s
}

#[test]
fn the_battery_bound_is_below_every_simulated_lap() {
    // Kv40 race car, one standing lap, every race within a 5 A cap: constant targets and the
    // DP's strategy (the fastest race of these).
    let sc = common::shipped("kv40-race.toml");
    let mut s = lap(&sc.car, 10.0);
    s.sim_dt_s = sc.sim.dt_s;
    let b = battery_bound(&sc.car, &sc.track, &s, &coarse()).unwrap();
    eprintln!(
        "kv40 lap: battery bound {:.2} s (SOC held {:.2} s, uncapped {:.2} s, final SOC ≤ {:.3}), {} ceilings",
        b.time_s, b.soc_held_s, b.uncapped_s, b.final_soc_max, b.solves
    );
    assert!(b.time_s >= b.uncapped_s && b.uncapped_s >= b.soc_held_s);
    assert!(
        b.time_s > b.soc_held_s + 1.0,
        "the battery should cost seconds"
    );
    let rules = sc.lap_rules();
    let race = |st: &[evlap::sim::Strategy<evlap::model::shift::ThresholdShift>]| {
        run_race(&sc.car, &sc.track, &sc.kernel(), &sc.car.params, st, &rules).1
    };
    let mut ds = seed_settings(&sc.car, 1.0, sc.sim.dt_s);
    ds.cap_a = 5.0;
    ds.max_iterations = 1;
    let sol = solve_lap(&sc.car, &sc.track, &ds).unwrap();
    let dp = to_strategy(
        &sol,
        sc.track.length_m,
        &sc.strategy.shift,
        1,
        &ExportSettings::default(),
    );
    let mut races = vec![("DP strategy".to_string(), race(&dp.attack_strategies()))];
    for kmh in [40.0, 55.0, 70.0] {
        let mut st = sc.strategy_at_kmh(kmh);
        st.battery_current_cap_a = Some(Profile::Constant(5.0));
        races.push((format!("constant {kmh} km/h"), race(&[st])));
    }
    for (name, o) in &races {
        eprintln!(
            "  {name}: {:.2} s, SOC {:.3}, feasible {}",
            o.total_time_s,
            o.soc_end(),
            o.feasible()
        );
        if o.feasible() {
            assert!(b.time_s <= o.total_time_s, "{name}: {b:?}");
        }
    }
    assert!(races[0].1.feasible());
}

#[test]
fn on_the_flat_from_the_steady_speed_the_bound_is_just_below_distance_over_speed() {
    // Closed form: the speed where the best full force under the cap balances the road load,
    // held over 400 m from a flying start at it (the SOC stays 1).
    let car = common::stiff_pack_car();
    let p = &car.params;
    let load = |v: f64| {
        0.5 * car.env.air_density_kgpm3 * p.drag_area_m2 * v * v
            + p.rolling_resistance * p.mass_kg * car.env.gravity_mps2
    };
    let (mut lo, mut hi) = (1.0, 29.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if common::full_force_n(&car, mid) > load(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let v = 0.5 * (lo + hi);
    let want = 400.0 / v;
    let mut s = lap(&car, 5.0);
    s.start = BoundStart::Flying { speed_mps: v };
    let b = battery_bound(&car, &Track::flat(400.0), &s, &coarse()).unwrap();
    eprintln!(
        "flat: steady {v:.4} m/s, closed form {want:.4} s, bound {:.4} s",
        b.time_s
    );
    assert!(b.time_s <= want);
    assert!(b.time_s >= 0.99 * want);
}

/// A 900 m loop with a 3 % climb, and the kv40 car on a pack of 0.3 A·h cells: the SOC falls by
/// about a third in a lap, so the battery matters.
fn small_pack_hill() -> (Car, Track) {
    let mut car = common::shipped("kv40-race.toml").car;
    car.params.cell_capacity_ah = 0.3;
    let track = Track::closed_loop(vec![0.0, 300.0, 600.0], vec![0.0, 9.0, 0.0], 900.0).unwrap();
    (car, track)
}

fn bound_on(car: &Car, track: &Track, grid_m: f64, bs: &BatteryBoundSettings) -> BatteryBound {
    battery_bound(car, track, &lap(car, grid_m), bs).unwrap()
}

/// The race of the DP's strategy on `track` (a real race: an upper value on the best race).
fn dp_raced(car: &Car, track: &Track, stage_m: f64, step_mps: f64) -> f64 {
    let sc = common::shipped("kv40-race.toml");
    let mut s = DpSettings::new(car, 1.0, sc.sim.dt_s);
    s.cap_a = 5.0;
    s.stage_m = stage_m;
    s.speed_step_mps = step_mps;
    s.levels = 10;
    s.max_iterations = 3;
    let sol = solve_lap(car, track, &s).unwrap();
    let st = to_strategy(
        &sol,
        track.length_m,
        &sc.strategy.shift,
        1,
        &ExportSettings::default(),
    );
    let kernel = Kernel::new(car, track, sc.sim);
    let o = run_race(
        car,
        track,
        &kernel,
        &car.params,
        &st.attack_strategies(),
        &sc.lap_rules(),
    )
    .1;
    assert!(o.feasible());
    o.total_time_s
}

#[test]
fn refining_brings_the_bound_and_the_dp_together_and_the_bound_stays_below_races() {
    let (car, track) = small_pack_hill();
    let fine_table = BatteryBoundSettings {
        checkpoint_m: 25.0,
        speed_step_mps: 0.05,
        soc_step: 0.0025,
        ..coarse()
    };
    let coarse_table = BatteryBoundSettings {
        checkpoint_m: 150.0,
        speed_step_mps: 0.4,
        soc_step: 0.02,
        ..coarse()
    };
    let lower_coarse = bound_on(&car, &track, 30.0, &coarse_table);
    let lower_fine = bound_on(&car, &track, 5.0, &fine_table);
    let upper_coarse = dp_raced(&car, &track, 10.0, 0.4);
    let upper_fine = dp_raced(&car, &track, 2.0, 0.1);
    eprintln!(
        "hill: bound {:.3} → {:.3} s (SOC held {:.3} s), DP's strategy raced {upper_coarse:.3} → {upper_fine:.3} s",
        lower_coarse.time_s, lower_fine.time_s, lower_fine.soc_held_s
    );
    assert!(lower_fine.time_s > lower_fine.soc_held_s + 1.0);
    assert!(upper_fine - lower_fine.time_s < upper_coarse - lower_coarse.time_s);
    assert!(lower_fine.time_s < upper_fine);

    // Every simulated race on the loop at the cap is slower than the bound.
    let sc = common::shipped("kv40-race.toml");
    let kernel = Kernel::new(&car, &track, sc.sim);
    let rules = sc.lap_rules();
    for kmh in [30.0, 45.0, 60.0] {
        let mut st = sc.strategy_at_kmh(kmh);
        st.battery_current_cap_a = Some(Profile::Constant(5.0));
        let o = run_race(&car, &track, &kernel, &car.params, &[st], &rules).1;
        eprintln!(
            "  constant {kmh} km/h: {:.3} s, SOC {:.3}, feasible {}",
            o.total_time_s,
            o.soc_end(),
            o.feasible()
        );
        assert!(o.feasible());
        assert!(lower_fine.time_s <= o.total_time_s);
        assert!(lower_coarse.time_s <= o.total_time_s);
    }
}

#[test]
fn bound_prints_the_battery_bound_and_the_best_of_the_bounds() {
    let (code, out, err) = common::evlap(&[
        "bound",
        "scenarios/kv40-race.toml",
        "--grid-m",
        "20",
        "--cap-a",
        "5",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("battery-aware bound"), "{out}");
    assert!(out.contains("reported bound (the best of these)"), "{out}");
}

#[test]
fn a_car_that_cannot_count_has_no_battery_bound_and_no_panic() {
    // The paper's car needs ≈ 222 Wh for three attacks on a ≈ 96 Wh pack: the battery-aware
    // bound has no race to bound (this used to panic in `evlap bound --rules` and `optimise`).
    let (code, _, err) = common::evlap(&[
        "bound",
        "scenarios/ene1-suzuka.toml",
        "--rules",
        "--grid-m",
        "20",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("battery-aware bound: none"), "{err}");
}
