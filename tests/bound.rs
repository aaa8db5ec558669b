//! The convex lower bound: tiny problems with known answers, validity against simulated laps and
//! races of the shipped cars, the energy budget, grid convergence, infeasible and bad input.

mod common;

use evlap::io::Scenario;
use evlap::model::Car;
use evlap::model::battery::Battery;
use evlap::model::breaker::BreakerState;
use evlap::model::controller::BatteryCurrentModel;
use evlap::model::motor::{DcMotor, Motor};
use evlap::model::profile::Profile;
use evlap::model::shift::ThresholdShift;
use evlap::model::table::Table1;
use evlap::model::track::{CornerLimit, Track};
use evlap::opt::bound::{
    BoundError, BoundProblem, BoundResult, BoundSettings, BoundSolution, BoundStart, BoundStatus,
    bound,
};
use evlap::sim::{LapRun, LapStatus, Strategy, run_lap};

// ---------------------------------------------------------------------------------------------
// Fixtures

/// An ideal car built on the KV-40 powertrain's shape: no motor, gear, controller or battery
/// losses, a constant open-circuit voltage of 52 V, and the given mass, drag area and rolling
/// resistance. Its battery power at the 5 A cap is exactly 260 W at the wheel.
fn ideal_car(mass_kg: f64, drag_area_m2: f64, rolling: f64) -> Car {
    let mut car = common::shipped("kv40-race.toml").car;
    car.params.mass_kg = mass_kg;
    car.params.drag_area_m2 = drag_area_m2;
    car.params.rolling_resistance = rolling;
    car.body.rotating_inertia_kgm2 = 0.0;
    let dc = DcMotor {
        torque_constant_nm_per_a: 0.1227,
        back_emf_vs_per_rad: 0.1227,
        armature_resistance_ohm: 0.0,
        no_load_current_a: 0.0,
        viscous_friction_nms_per_rad: 0.0,
    };
    let currents: Vec<f64> = (0..=30).map(|i| i as f64).collect();
    let speeds: Vec<f64> = (0..=45).map(|i| i as f64 * 100.0).collect();
    car.motor = Motor {
        torque_map: dc.torque_map(&currents, &speeds).unwrap(),
        back_emf_vs_per_rad: dc.back_emf_vs_per_rad,
        armature_resistance_ohm: 0.0,
    };
    car.drivetrain.chain_efficiency = 1.0;
    car.drivetrain.hub_efficiencies = vec![1.0; car.drivetrain.gears()];
    car.gears = car.drivetrain.gear_table(car.body.wheel_radius_m);
    car.controller.efficiency = 1.0;
    car.controller.model = BatteryCurrentModel::PowerBalance;
    car.battery = Battery {
        cell_ocv_v: Table1::new("soc", vec![0.0, 1.0], vec![1.3, 1.3]).unwrap(),
        cell_resistance_ohm: Table1::new("soc", vec![0.0, 1.0], vec![0.0, 0.0]).unwrap(),
        cells_in_series: 40,
        strings_in_parallel: 1,
        extra_resistance_ohm: 0.0,
        cutoff_voltage_v: 0.0,
    };
    car
}

/// Settings for the continuous model (no kernel lag), one flying lap at `speed_mps`.
fn continuous(car: &Car, speed_mps: f64) -> BoundSettings {
    let mut s = BoundSettings::new(car, 1.0);
    s.sim_dt_s = 0.0;
    s.start = BoundStart::Flying { speed_mps };
    s
}

fn solved(r: &BoundResult) -> &BoundSolution {
    assert!(
        matches!(r.status, BoundStatus::Solved | BoundStatus::AlmostSolved),
        "status {:?}",
        r.status
    );
    r.solution.as_ref().unwrap()
}

/// Root of an increasing function by bisection.
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Runs `attacks` laps on one charge, each starting as the scenario says, with the SOC and the
/// breaker's heat carried over.
fn race(sc: &Scenario, strategies: &[Strategy<ThresholdShift>]) -> Vec<LapRun> {
    let k = sc.kernel();
    let (mut soc, mut heat) = (sc.start.soc, sc.start.breaker);
    let mut out = Vec::new();
    for st in strategies {
        let start = sc.start_with(soc, heat, &st.target_speed_mps);
        let run = run_lap(&sc.car, &sc.track, &k, &sc.car.params, st, &start);
        soc = run.end.soc;
        heat = run.end.breaker;
        out.push(run);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Tiny problems with known answers

#[test]
fn lossless_flat_lap_under_a_speed_cap_takes_length_over_cap() {
    let mut car = ideal_car(85.0, 0.0, 0.0);
    car.brakes.max_decel_mps2 = 5.0;
    car.brakes.response_time_s = 1e-4;
    let mut track = Track::flat(1000.0);
    track.corner_limit = Some(CornerLimit {
        lateral_accel_mps2: 5.0,
        brake_decel_mps2: 5.0,
        envelope_mps: Table1::new("distance_m", vec![0.0, 1000.0], vec![10.0, 10.0]).unwrap(),
    });
    let r = bound(&car, &track, &continuous(&car, 10.0)).unwrap();
    let t = solved(&r).total_time_s;
    // The brakes hold the car within 1e-4 s × (260 W / (10 m/s · 85 kg)) ≈ 3e-5 m/s of the cap.
    // Up to the solver's duality gap, 1e-6.
    assert!(t <= 100.0 * (1.0 + 1e-6), "bound {t} s above L/v = 100 s");
    assert!(
        t >= 100.0 * (1.0 - 1e-4),
        "bound {t} s far below L/v = 100 s"
    );
}

#[test]
fn flat_power_limited_lap_runs_at_the_steady_speed() {
    let car = ideal_car(85.0, 0.0455, 0.0035);
    let k = 0.5 * car.env.air_density_kgpm3 * car.params.drag_area_m2;
    let roll = 0.0035 * 85.0 * car.env.gravity_mps2;
    let power_w = 52.0 * 5.0;
    let v_s = bisect(|v| k * v * v * v + roll * v - power_w, 1.0, 50.0);
    let track = Track::flat(3000.0);
    let r = bound(&car, &track, &continuous(&car, v_s)).unwrap();
    let t = solved(&r).total_time_s;
    let want = 3000.0 / v_s;
    assert!(
        t <= want * (1.0 + 1e-6),
        "bound {t} s above the steady lap {want} s"
    );
    assert!(
        t >= want * (1.0 - 1e-3),
        "bound {t} s far below the steady lap {want} s"
    );
}

#[test]
fn pure_energy_budget_gives_the_constant_speed_of_the_budget() {
    // A car so light that its kinetic energy is negligible (0.1 kg: 5 J of kinetic energy against
    // a 5.5 kJ budget, coasting distance m/k ≈ 4 m): the optimum spends the budget E on drag at
    // one constant speed, k v² L = E, T = L √(kL/E). (The bound may use the 5 J at the end.)
    let car = ideal_car(0.1, 0.0455, 0.0);
    let k = 0.5 * car.env.air_density_kgpm3 * car.params.drag_area_m2;
    let (l, v) = (2000.0, 10.0);
    let e = k * v * v * l;
    let mut s = continuous(&car, v);
    s.energy_budget_j = Some(e);
    let r = bound(&car, &Track::flat(l), &s).unwrap();
    let sol = solved(&r);
    let want = l / v;
    assert!(sol.energy_budget_binds);
    assert!(
        sol.total_time_s <= want * (1.0 + 1e-6),
        "{} s",
        sol.total_time_s
    );
    assert!(
        sol.total_time_s >= want * (1.0 - 1e-3),
        "{} s",
        sol.total_time_s
    );
    // The dual is the derivative of T = L √(kL/E): dT/dE = −T/(2E).
    let want_dual = want / (2.0 * e);
    let rel = (sol.time_per_energy_s_per_j - want_dual).abs() / want_dual;
    assert!(
        rel < 0.01,
        "dual {} vs {want_dual} s/J",
        sol.time_per_energy_s_per_j
    );
}

#[test]
fn identical_attacks_share_the_budget_equally() {
    // With a constant OCV and no resistance nothing distinguishes the attacks: three attacks on
    // a budget E take three times one lap on E/3.
    let car = ideal_car(85.0, 0.0455, 0.0035);
    let track = Track::closed_loop(vec![0.0, 800.0], vec![0.0, 12.0], 2000.0).unwrap();
    let mut s = BoundSettings::new(&car, 1.0);
    s.sim_dt_s = 0.0;
    s.grid_step_m = 10.0;
    let free = solved(&bound(&car, &track, &s).unwrap()).energy_j;
    s.energy_budget_j = Some(0.8 * free);
    let lap = solved(&bound(&car, &track, &s).unwrap()).clone();
    assert!(lap.energy_budget_binds);
    s.attacks = 3;
    s.energy_budget_j = Some(3.0 * 0.8 * free);
    let r = bound(&car, &track, &s).unwrap();
    let race = solved(&r);
    assert_eq!(race.attacks.len(), 3);
    let rel = (race.total_time_s - 3.0 * lap.total_time_s).abs() / race.total_time_s;
    assert!(
        rel < 1e-5,
        "race {} s vs 3 × {} s",
        race.total_time_s,
        lap.total_time_s
    );
}

// ---------------------------------------------------------------------------------------------
// Validity: never above a simulated lap or race of the same car

/// Laps of `sc` at constant targets, with and without a lower battery-current cap and a
/// pulse-and-glide cap profile.
fn strategies(sc: &Scenario, targets_kmh: &[f64]) -> Vec<Strategy<ThresholdShift>> {
    let mut out = Vec::new();
    for &v in targets_kmh {
        out.push(sc.strategy_at_kmh(v));
    }
    let mut capped = sc.strategy_at_kmh(targets_kmh[targets_kmh.len() - 1]);
    capped.battery_current_cap_a = Some(Profile::Constant(3.5));
    out.push(capped);
    let mut pulse = sc.strategy_at_kmh(targets_kmh[targets_kmh.len() - 1]);
    let knots: Vec<f64> = (0..=60).map(|i| i as f64 * 100.0).collect();
    let caps: Vec<f64> = (0..=60)
        .map(|i| if i % 2 == 0 { 5.0 } else { 3.0 })
        .collect();
    pulse.battery_current_cap_a = Some(Profile::from_knots(knots, caps).unwrap());
    out.push(pulse);
    out
}

/// Checks, for every finished lap, the bound of one lap with the lap's own start, with the
/// energy budget set to the lap's energy and the reserve SOC to its end SOC (both budgets then
/// bind or nearly so), on the given grid.
fn assert_laps_above_bound(name: &str, targets_kmh: &[f64], grid_m: f64) {
    let sc = common::shipped(name);
    let k = sc.kernel();
    let mut best = f64::INFINITY;
    let mut free = common::lap_settings(&sc);
    free.grid_step_m = grid_m;
    let t_free = solved(&bound(&sc.car, &sc.track, &free).unwrap()).total_time_s;
    for st in strategies(&sc, targets_kmh) {
        let start = sc.start_with(sc.start.soc, sc.start.breaker, &st.target_speed_mps);
        let run = run_lap(&sc.car, &sc.track, &k, &sc.car.params, &st, &start);
        let s = &run.summary;
        assert_eq!(s.status, LapStatus::Finished, "{name}: {st:?}");
        best = best.min(s.lap_time_s);
        assert!(
            t_free <= s.lap_time_s,
            "{name}: bound {t_free} s above the lap {} s",
            s.lap_time_s
        );
        let mut tight = free.clone();
        tight.energy_budget_j = Some(s.energy_wh * 3600.0);
        tight.soc_reserve = s.soc_end;
        let r = bound(&sc.car, &sc.track, &tight).unwrap();
        let t = solved(&r).total_time_s;
        eprintln!(
            "{name}: lap {:.1} s, {:.2} Wh, SOC → {:.3}; bound {t:.1} s with that budget, {t_free:.1} s free",
            s.lap_time_s, s.energy_wh, s.soc_end
        );
        assert!(
            t <= s.lap_time_s,
            "{name}: bound {t} s above the lap {} s on its own budget",
            s.lap_time_s
        );
    }
    eprintln!(
        "{name}: best lap {best:.1} s, bound {t_free:.1} s, gap {:.1} %",
        100.0 * (best / t_free - 1.0)
    );
}

#[test]
fn bound_is_below_every_simulated_kv40_lap() {
    assert_laps_above_bound("kv40-race.toml", &[40.0, 55.0, 70.0, 120.0], 10.0);
}

#[test]
fn bound_is_below_every_simulated_ene1_lap() {
    // Above ≈ 30 km/h the paper's car sags below the cut-off before the line.
    assert_laps_above_bound("ene1-suzuka.toml", &[15.0, 20.0, 25.0, 30.0], 10.0);
}

#[test]
fn bound_is_below_simulated_races() {
    let sc = common::shipped("kv40-race.toml");
    // Plans that finish all three attacks on the 96 Wh pack (faster ones sag below the cut-off
    // in the third attack): per-attack targets in km/h and a battery-current cap.
    let plans: [([f64; 3], Option<f64>); 3] = [
        ([40.0, 40.0, 40.0], None),
        ([45.0, 45.0, 45.0], Some(4.0)),
        ([60.0, 45.0, 38.0], Some(4.5)),
    ];
    let mut s = common::lap_settings(&sc);
    s.attacks = 3;
    for (plan, cap) in plans {
        let sts: Vec<_> = plan
            .iter()
            .map(|&v| Strategy {
                battery_current_cap_a: cap.map(Profile::Constant),
                ..sc.strategy_at_kmh(v)
            })
            .collect();
        let runs = race(&sc, &sts);
        for r in &runs {
            assert_eq!(r.summary.status, LapStatus::Finished);
            assert!(r.summary.breaker_trips == 0);
        }
        let total: f64 = runs.iter().map(|r| r.summary.lap_time_s).sum();
        let energy: f64 = runs.iter().map(|r| r.summary.energy_wh).sum();
        let mut tight = s.clone();
        tight.energy_budget_j = Some(energy * 3600.0);
        tight.soc_reserve = runs[2].summary.soc_end;
        let r = bound(&sc.car, &sc.track, &tight).unwrap();
        let b = solved(&r);
        eprintln!(
            "race {plan:?} cap {cap:?}: {total:.1} s, {energy:.2} Wh, SOC → {:.3}; bound {:.1} s ({:.1} + {:.1} + {:.1})",
            runs[2].summary.soc_end,
            b.total_time_s,
            b.attacks[0].time_s,
            b.attacks[1].time_s,
            b.attacks[2].time_s
        );
        assert!(
            b.total_time_s <= total,
            "bound {} s above the race {total} s",
            b.total_time_s
        );
    }
}

#[test]
fn speed_ceiling_is_above_every_simulated_speed() {
    for name in ["kv40-race.toml", "ene1-suzuka.toml"] {
        let sc = common::shipped(name);
        let p = BoundProblem::new(&sc.car, &sc.track, &common::lap_settings(&sc)).unwrap();
        let k = sc.kernel();
        let mut closest = f64::INFINITY;
        for st in strategies(&sc, &[30.0, 60.0, 200.0]) {
            let run = run_lap(&sc.car, &sc.track, &k, &sc.car.params, &st, &sc.start);
            let tr = &run.trace;
            for i in 0..tr.len() {
                let ceiling = p.grid.speed_ceiling_mps(tr.distance_m[i]);
                if tr.distance_m[i] > 50.0 {
                    closest = closest.min(ceiling - tr.speed_mps[i]);
                }
                assert!(
                    tr.speed_mps[i] <= ceiling + 1e-9,
                    "{name}: {} m/s at {} m above the ceiling {ceiling} m/s",
                    tr.speed_mps[i],
                    tr.distance_m[i]
                );
            }
        }
        eprintln!("{name}: closest approach to the ceiling after 50 m {closest:.4} m/s");
    }
}

#[test]
fn seed_profile_drives_a_lap_no_faster_than_the_bound() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    s.grid_step_m = 10.0;
    let r = bound(&sc.car, &sc.track, &s).unwrap();
    let sol = solved(&r);
    let st = Strategy {
        target_speed_mps: sol.seed_profile(0).unwrap(),
        ..sc.strategy.clone()
    };
    let run = run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &st,
        &sc.start,
    );
    assert_eq!(run.summary.status, LapStatus::Finished);
    eprintln!(
        "seeded lap {:.1} s, bound {:.1} s",
        run.summary.lap_time_s, sol.total_time_s
    );
    assert!(run.summary.lap_time_s >= sol.total_time_s);
}

// ---------------------------------------------------------------------------------------------
// The energy budget, the grid, infeasible and bad input

#[test]
fn a_tight_energy_budget_binds_and_costs_time() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    s.grid_step_m = 10.0;
    let p = BoundProblem::new(&sc.car, &sc.track, &s).unwrap();
    let free = p.solve().unwrap();
    let free = solved(&free).clone();
    assert!(!free.energy_budget_binds);
    assert!(free.time_per_energy_s_per_j.abs() < 1e-9);
    let budgets: Vec<f64> = [1.0, 0.9, 0.8, 0.7]
        .iter()
        .map(|f| f * free.energy_j)
        .collect();
    let swept = p.solve_budgets(&budgets).unwrap();
    let mut prev = free.total_time_s;
    for (i, r) in swept.iter().enumerate().skip(1) {
        let sol = solved(r);
        assert!(sol.energy_budget_binds, "budget {} J", budgets[i]);
        assert!(sol.energy_j <= budgets[i] * (1.0 + 1e-6));
        assert!(sol.time_per_energy_s_per_j > 0.0);
        assert!(
            sol.total_time_s > prev,
            "{} s after {prev} s",
            sol.total_time_s
        );
        prev = sol.total_time_s;
    }
    // The sweep reuses the solver but gives what separate solves give.
    let mut one = s.clone();
    one.energy_budget_j = Some(budgets[2]);
    let single = bound(&sc.car, &sc.track, &one).unwrap();
    let (a, b) = (solved(&single).total_time_s, solved(&swept[2]).total_time_s);
    assert!((a - b).abs() < 1e-6 * a, "{a} vs {b}");
    // The duals bracket the secant slope of the convex curve time(budget).
    let (t8, t7) = (
        solved(&swept[2]).total_time_s,
        solved(&swept[3]).total_time_s,
    );
    let slope = (t7 - t8) / (budgets[2] - budgets[3]);
    let (d8, d7) = (
        solved(&swept[2]).time_per_energy_s_per_j,
        solved(&swept[3]).time_per_energy_s_per_j,
    );
    eprintln!("duals {d8:.3e} ≤ slope {slope:.3e} ≤ {d7:.3e} s/J");
    assert!(d8 <= slope * (1.0 + 1e-3) && slope <= d7 * (1.0 + 1e-3));
}

#[test]
fn halving_the_grid_step_changes_the_bound_by_less_than_half_a_percent() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    let mut t = Vec::new();
    for h in [5.0, 2.5] {
        s.grid_step_m = h;
        let r = bound(&sc.car, &sc.track, &s).unwrap();
        t.push(solved(&r).total_time_s);
    }
    let rel = (t[1] - t[0]).abs() / t[1];
    eprintln!(
        "bound at 5 m {:.2} s, at 2.5 m {:.2} s: {:.3} %",
        t[0],
        t[1],
        100.0 * rel
    );
    assert!(rel < 0.005);
}

#[test]
fn a_climb_the_car_cannot_take_is_infeasible() {
    let sc = common::shipped("kv40-race.toml");
    // 30 % for 200 m: the grade force (≈ 240 N) is far above the lowest gear's ≈ 90 N.
    let track = Track::closed_loop(vec![0.0, 500.0, 700.0], vec![0.0, 0.0, 60.0], 1300.0).unwrap();
    let r = bound(&sc.car, &track, &common::lap_settings(&sc)).unwrap();
    assert_eq!(r.status, BoundStatus::Infeasible);
    assert!(r.solution.is_none());
    let stuck = r.stuck_at_m.expect("the ceiling shows where the car stops");
    assert!(stuck > 500.0 && stuck < 700.0, "stuck at {stuck} m");
}

#[test]
fn a_budget_below_the_rolling_work_is_infeasible() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    s.grid_step_m = 20.0;
    // Rolling resistance alone needs C_rr m g L ≈ 4.7 Wh at the wheel.
    s.energy_budget_j = Some(2.0 * 3600.0);
    let r = bound(&sc.car, &sc.track, &s).unwrap();
    assert_eq!(r.status, BoundStatus::Infeasible);
}

#[test]
fn bad_settings_are_errors_not_outcomes() {
    let sc = common::shipped("kv40-race.toml");
    let base = common::lap_settings(&sc);
    let cases: Vec<(&str, BoundSettings)> = vec![
        (
            "grid_step_m",
            BoundSettings {
                grid_step_m: 0.0,
                ..base.clone()
            },
        ),
        (
            "attacks",
            BoundSettings {
                attacks: 0,
                ..base.clone()
            },
        ),
        (
            "soc_reserve",
            BoundSettings {
                soc_reserve: 1.0,
                ..base.clone()
            },
        ),
        (
            "energy_budget_j",
            BoundSettings {
                energy_budget_j: Some(-1.0),
                ..base.clone()
            },
        ),
        (
            "battery_current_cap_a",
            BoundSettings {
                battery_current_cap_a: f64::NAN,
                ..base.clone()
            },
        ),
        (
            "sim_dt_s",
            BoundSettings {
                sim_dt_s: -0.1,
                ..base.clone()
            },
        ),
    ];
    for (field, s) in cases {
        match BoundProblem::new(&sc.car, &sc.track, &s) {
            Err(BoundError::Setting { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected a setting error, got {other:?}"),
        }
    }
    let p = BoundProblem::new(
        &sc.car,
        &sc.track,
        &BoundSettings {
            grid_step_m: 50.0,
            ..base
        },
    )
    .unwrap();
    assert!(matches!(
        p.solve_budgets(&[1e5, 0.0]),
        Err(BoundError::Setting { .. })
    ));
}

#[test]
fn a_motor_map_with_torque_at_zero_current_is_rejected() {
    let mut sc = common::shipped("kv40-race.toml");
    let dc = DcMotor {
        no_load_current_a: -0.5,
        ..DcMotor::MAXON_RE65_48V
    };
    sc.car.motor.torque_map = dc.torque_map(&[0.0, 10.0, 20.0], &[0.0, 4000.0]).unwrap();
    let r = BoundProblem::new(&sc.car, &sc.track, &common::lap_settings(&sc));
    assert!(matches!(r, Err(BoundError::Car(_))), "{r:?}");
}

#[test]
fn the_first_attack_counts_the_breaker_heat_it_starts_with() {
    // A breaker that starts near its trip heat leaves less ∫I² for the first attack; with the
    // heat limit off the start state does not matter.
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    s.grid_step_m = 20.0;
    s.battery_current_cap_a = 12.0;
    let cold = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    s.initial_breaker = BreakerState {
        fast: 0.5,
        slow: 0.9,
    };
    let hot = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    s.breaker_heat_limit = false;
    let none = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    eprintln!("12 A cap: cold {cold:.1} s, hot {hot:.1} s, no heat limit {none:.1} s");
    assert!(hot > cold);
    assert!(none <= cold);
}

// ---------------------------------------------------------------------------------------------
// The command

#[test]
fn bound_command_prints_and_writes_only_with_out() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::root().join("scenarios/kv40-race.toml");
    let run = |extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_evlap"))
            .current_dir(dir.path())
            .arg("bound")
            .arg(&scenario)
            .args(["--grid-m", "20"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let text = run(&["--budget-wh", "20"]);
    assert!(text.contains("status solved"), "{text}");
    assert!(text.contains("the budget binds"), "{text}");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "wrote without --out"
    );

    let json = run(&["--json", "--attacks", "3", "--out", "res"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["result"]["status"], "solved");
    let attacks = v["result"]["solution"]["attacks"].as_array().unwrap();
    assert_eq!(attacks.len(), 3);
    let csv = std::fs::read_to_string(dir.path().join("res/bound_profile.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("attack,distance_m,speed_mps,speed_kmh"));
    assert_eq!(
        lines.count(),
        3 * (attacks[0]["node_speed_mps"].as_array().unwrap().len())
    );
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("res/bound.json")).unwrap())
            .unwrap();
    assert_eq!(written, v);

    // --rules: the scenario's race rules and the search's largest cap, as `evlap optimise` uses
    // them; at a lower cap the rules' bound is slower. (Against the plain three attacks, which
    // have no rest between them, the rules' bound may be slower or faster: the reserve and the
    // heat margin tighten it, the breaker cooling in the rest relaxes it.)
    let time = |v: &serde_json::Value| v["result"]["solution"]["total_time_s"].as_f64().unwrap();
    let rules: serde_json::Value = serde_json::from_str(&run(&["--json", "--rules"])).unwrap();
    let st = &rules["settings"];
    assert_eq!(st["attacks"], 3);
    assert_eq!(st["soc_reserve"], 0.05);
    assert_eq!(st["breaker_heat_margin"], 0.9);
    assert_eq!(st["rest_s"], 600.0);
    assert!((st["battery_current_cap_a"].as_f64().unwrap() - 8.0 * 1.15).abs() < 1e-9);
    let at5: serde_json::Value =
        serde_json::from_str(&run(&["--json", "--rules", "--cap-a", "5"])).unwrap();
    assert!(time(&at5) > time(&rules), "{} {}", time(&at5), time(&rules));
    assert!(run(&["--rules"]).contains("cooling 600 s between attacks"));

    for args in [["--attacks", "2"], ["--grid-m", "0"]] {
        let bad = std::process::Command::new(env!("CARGO_BIN_EXE_evlap"))
            .arg("bound")
            .arg(&scenario)
            .args(args)
            .output()
            .unwrap();
        assert_eq!(bad.status.code(), Some(2), "{args:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Validity for the optimiser's races: overload caps, pulse-and-glide, per-attack plans, flying
// starts, and races that run the pack down close to its cut-off

use evlap::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};
use evlap::sim::race::{AttackStart, RaceRules, run_race};

/// The kv40 race rules with the given start.
fn kv40_rules(sc: &Scenario, start: AttackStart) -> RaceRules {
    RaceRules { start, ..sc.race }
}

/// Runs `plan` under `rules`; `Some((time, energy Wh, end SOC, peak current))` if it counts.
fn counted(sc: &Scenario, plan: &RaceStrategy, rules: &RaceRules) -> Option<(f64, f64, f64, f64)> {
    let (_, out) = run_race(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &plan.attack_strategies(),
        rules,
    );
    let peak = out
        .attacks
        .iter()
        .map(|a| a.max_battery_current_a)
        .fold(0.0, f64::max);
    out.feasible()
        .then(|| (out.total_time_s, out.energy_wh(), out.soc_end(), peak))
}

/// A race plan: a target profile at `knots` (km/h), a cap profile (A) and per-attack
/// (speed, cap) scales.
fn plan(sc: &Scenario, targets_kmh: &[f64], caps_a: &[f64], scales: &[(f64, f64)]) -> RaceStrategy {
    let lap = sc.track.length_m;
    let even = |n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| lap * i as f64 / (n - 1).max(1) as f64)
            .collect()
    };
    RaceStrategy {
        shift: sc.strategy.shift.clone(),
        target: KnotProfile {
            distance_m: even(targets_kmh.len()),
            values: targets_kmh.iter().map(|v| v / 3.6).collect(),
        },
        current_cap: Some(KnotProfile {
            distance_m: even(caps_a.len()),
            values: caps_a.to_vec(),
        }),
        attacks: scales
            .iter()
            .map(|&(speed_scale, cap_scale)| AttackPlan {
                speed_scale,
                cap_scale,
                target_mps: None,
                cap_a: None,
                sections: None,
            })
            .collect(),
    }
}

/// The largest battery current any attack of `p` may draw, A.
fn largest_cap(p: &RaceStrategy) -> f64 {
    let caps = p.current_cap.as_ref().unwrap();
    p.attacks
        .iter()
        .map(|a| {
            caps.values
                .iter()
                .fold(0.0f64, |m, &c| m.max(c * a.cap_scale))
        })
        .fold(0.0, f64::max)
}

/// Plans that draw up to 8 A: constant caps eased off attack by attack, 7.5 A bursts,
/// pulse-and-glide between 8 and 3 A, an 8 A cap scaled down per attack, fast targets on a low
/// cap. Not all of them count under every start: the tests count those that do.
fn race_plans(sc: &Scenario) -> Vec<RaceStrategy> {
    let down = [(1.0, 1.0), (1.0, 0.9), (0.95, 0.8)];
    let down2 = [(1.0, 1.0), (1.0, 0.85), (0.95, 0.7)];
    // 7.5 A bursts at every sixth cap knot, 4.5 A between.
    let burst: Vec<f64> = (0..49)
        .map(|i| if i % 6 == 0 { 7.5 } else { 4.5 })
        .collect();
    // Pulse-and-glide: 8 A and 3 A at alternate knots 121 m apart.
    let pulse: Vec<f64> = (0..49)
        .map(|i| if i % 2 == 0 { 8.0 } else { 3.0 })
        .collect();
    vec![
        plan(sc, &[42.0, 42.0], &[5.5, 5.5], &down),
        plan(
            sc,
            &[45.0, 45.0],
            &[6.0, 6.0],
            &[(1.0, 1.0), (0.97, 0.85), (0.92, 0.7)],
        ),
        plan(sc, &[46.0, 46.0], &burst, &down2),
        plan(sc, &[50.0, 50.0], &burst, &down2),
        plan(
            sc,
            &[44.0, 44.0],
            &pulse,
            &[(1.0, 1.0), (1.0, 0.8), (0.95, 0.65)],
        ),
        plan(
            sc,
            &[40.0, 40.0],
            &[8.0, 8.0],
            &[(1.0, 0.75), (1.0, 0.7), (0.95, 0.65)],
        ),
        plan(sc, &[40.0, 40.0], &[5.0, 5.0], &[(1.0, 1.0); 3]),
        plan(
            sc,
            &[60.0, 60.0],
            &[4.5, 4.5],
            &[(1.1, 1.0), (1.0, 0.95), (0.9, 0.85)],
        ),
    ]
}

#[test]
fn bound_is_below_overload_and_pulse_and_glide_races_up_to_8_a() {
    let sc = common::shipped("kv40-race.toml");
    let rules = kv40_rules(&sc, AttackStart::Standing);
    let s = BoundSettings::for_race(&sc.car, &sc.sim, &rules, 8.0, 0.0);
    let r = bound(&sc.car, &sc.track, &s).unwrap();
    let b = solved(&r).total_time_s;
    let plans = race_plans(&sc);
    let mut n = 0;
    for p in &plans {
        assert!(largest_cap(p) <= 8.0 + 1e-12);
        let Some((t, e, soc, peak)) = counted(&sc, p, &rules) else {
            continue;
        };
        n += 1;
        eprintln!(
            "race {t:.1} s, {e:.1} Wh, SOC → {soc:.3}, peak {peak:.2} A; bound {b:.1} s ({:.1} % below)",
            100.0 * (1.0 - b / t)
        );
        assert!(b <= t, "bound {b} s above a counted race of {t} s");
    }
    assert!(
        n >= 4,
        "only {n} of the plans count: the test lost its races"
    );
    let _ = b;
}

#[test]
fn bound_is_below_races_run_down_close_to_the_cut_off() {
    // Plans that ease off attack by attack so that attack 3 still finishes: the lowest end SOC
    // of those that count is close to where the 40 V cut-off ends a lap at their currents.
    let sc = common::shipped("kv40-race.toml");
    let rules = kv40_rules(&sc, AttackStart::Standing);
    let mut lowest = (f64::INFINITY, None);
    for (kmh, cap, ease) in [
        (45.0, 6.0, 0.85),
        (46.0, 6.0, 0.8),
        (44.0, 6.5, 0.8),
        (48.0, 5.5, 0.85),
    ] {
        let p = plan(
            &sc,
            &[kmh, kmh],
            &[cap, cap],
            &[(1.0, 1.0), (0.97, ease), (0.92, ease * ease)],
        );
        if let Some(race) = counted(&sc, &p, &rules)
            && race.2 < lowest.0
        {
            lowest = (race.2, Some(race));
        }
    }
    let (t, e, soc, peak) = lowest.1.expect("a constant target counts");
    assert!(soc < 0.25, "SOC {soc}: not close to the cut-off");
    let mut s = BoundSettings::for_race(&sc.car, &sc.sim, &rules, 6.5, 0.0);
    let free = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    s.energy_budget_j = Some(e * 3600.0);
    s.soc_reserve = soc;
    let tight = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    eprintln!(
        "race {t:.1} s, {e:.2} Wh, SOC → {soc:.3}, peak {peak:.2} A; bound {tight:.1} s on its budget, {free:.1} s free"
    );
    assert!(tight <= t && free <= tight + 1e-6 * tight);
}

#[test]
fn bound_is_below_flying_start_races() {
    let sc = common::shipped("kv40-race.toml");
    // Flying at each attack's own target, and at a fixed speed.
    for (start, v_max) in [
        (AttackStart::Flying(None), 66.0 / 3.6),
        (AttackStart::Flying(Some(50.0 / 3.6)), 0.0),
    ] {
        let rules = kv40_rules(&sc, start);
        let s = BoundSettings::for_race(&sc.car, &sc.sim, &rules, 8.0, v_max);
        let b = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
        let mut n = 0;
        for p in race_plans(&sc) {
            if let Some((t, ..)) = counted(&sc, &p, &rules) {
                n += 1;
                eprintln!("{start:?}: race {t:.1} s, bound {b:.1} s");
                assert!(b <= t, "{start:?}: bound {b} s above the race {t} s");
            }
        }
        assert!(n >= 2, "{start:?}: only {n} plans count");
    }
}

#[test]
fn the_heat_margin_and_the_rests_tighten_the_bound_in_order() {
    // A lower margin and shorter rests leave the breaker less heat: the bound cannot fall.
    let sc = common::shipped("kv40-race.toml");
    let mut s = BoundSettings::for_race(&sc.car, &sc.sim, &sc.race, 8.0, 0.0);
    s.grid_step_m = 20.0;
    s.breaker_heat_margin = 1.0;
    s.rest_s = f64::INFINITY;
    let loose = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    s.rest_s = 600.0;
    let rested = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    s.breaker_heat_margin = 0.6;
    let tight = solved(&bound(&sc.car, &sc.track, &s).unwrap()).total_time_s;
    eprintln!(
        "8 A race: cold starts {loose:.6} s, 600 s rests {rested:.6} s, margin 0.6 {tight:.1} s"
    );
    // Up to the solver's accuracy on the race program (its duality gap is 1e-6 of the time).
    assert!(rested >= loose * (1.0 - 2e-6));
    assert!(tight > rested);
}

#[test]
fn the_optimisers_best_race_is_above_the_bound_it_reports() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let (code, _, err) = common::evlap(&[
        "optimise",
        "scenarios/kv40-race.toml",
        "--evals",
        "3000",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("run/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["feasible"], true);
    let (race, b) = (
        summary["race_time_s"].as_f64().unwrap(),
        summary["bound_s"].as_f64().unwrap(),
    );
    eprintln!("optimiser's best race {race:.1} s, bound {b:.1} s");
    assert!(
        b > 0.0 && b <= race,
        "bound {b} s above the best race {race} s"
    );
    // The reported bound is the best of the plain, the tightened and the battery-aware one.
    let plain = summary["bound_plain_s"].as_f64().unwrap();
    let tight = summary["bound_tightened_s"].as_f64().unwrap();
    let battery = summary["bound_battery_s"].as_f64().unwrap_or(0.0);
    assert!(summary["bound_tightened_solves"].as_u64().unwrap() > 1);
    assert_eq!(b, plain.max(tight).max(battery));
}

// ---------------------------------------------------------------------------------------------
// The partition on the charge drawn

use evlap::opt::bound::partition::{PartitionSettings, partition_bound};

/// The cumulative charge a race has drawn at each of the bound's checkpoints, C, read off the
/// traces (SOC by coulomb count) by interpolation in distance.
fn charge_at_checkpoints(sc: &Scenario, runs: &[LapRun], checkpoints: &[(usize, f64)]) -> Vec<f64> {
    let capacity_c = 3600.0
        * sc.car
            .battery
            .pack_capacity_ah(sc.car.params.cell_capacity_ah);
    let soc0 = runs[0].trace.soc[0];
    checkpoints
        .iter()
        .map(|&(a, d)| {
            let tr = &runs[a].trace;
            let j = tr
                .distance_m
                .partition_point(|&x| x < d)
                .min(tr.soc.len() - 1);
            let soc = if j == 0 {
                tr.soc[0]
            } else {
                let (d0, d1) = (tr.distance_m[j - 1], tr.distance_m[j]);
                let w = if d1 > d0 {
                    ((d - d0) / (d1 - d0)).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                tr.soc[j - 1] + w * (tr.soc[j] - tr.soc[j - 1])
            };
            let end = runs[a].end.soc;
            // Past the finish the attack has drawn all it draws.
            (soc0
                - if d >= tr.distance_m[tr.distance_m.len() - 1] {
                    end
                } else {
                    soc
                })
                * capacity_c
        })
        .collect()
}

#[test]
fn every_counted_race_lies_in_a_piece_of_the_partition_whose_bound_is_below_it() {
    let sc = common::shipped("kv40-race.toml");
    let rules = kv40_rules(&sc, AttackStart::Standing);
    let mut s = BoundSettings::for_race(&sc.car, &sc.sim, &rules, 8.0, 0.0);
    s.grid_step_m = 20.0;
    let ps = PartitionSettings {
        max_solves: 15,
        ..PartitionSettings::default()
    };
    let pb = partition_bound(&sc.car, &sc.track, &s, &ps, &|_, _| {})
        .unwrap()
        .unwrap();
    eprintln!(
        "partition: {:.1} s after {} solves ({} open, {} closed), unpartitioned {:.1} s",
        pb.time_s, pb.solves, pb.open_pieces, pb.closed_pieces, pb.unpartitioned_s
    );
    assert!(
        pb.time_s > pb.unpartitioned_s * 1.005,
        "the partition did not tighten"
    );
    assert!(pb.solves <= 15 && pb.open_pieces == pb.pieces.len());
    let checkpoints = BoundProblem::new(&sc.car, &sc.track, &s)
        .unwrap()
        .checkpoints();
    let races = counted_races(&sc, &rules, &checkpoints);
    assert!(races.len() >= 4, "only {} plans count", races.len());
    for (t, q) in &races {
        let t = *t;
        let inside: Vec<f64> = pb
            .pieces
            .iter()
            .filter(|(b, _)| {
                q.iter().enumerate().all(|(c, &qc)| {
                    qc >= b.lower_c.get(c).copied().unwrap_or(0.0) - 1e-6
                        && qc <= b.upper_c.get(c).copied().unwrap_or(f64::INFINITY) + 1e-6
                })
            })
            .map(|(_, t)| *t)
            .collect();
        eprintln!(
            "race {t:.1} s in {} piece(s), bounds {inside:.1?}",
            inside.len()
        );
        assert!(
            !inside.is_empty(),
            "a counted race of {t} s lies in no open piece"
        );
        assert!(
            inside.iter().all(|&b| b <= t),
            "a piece's bound is above its race of {t} s"
        );
        assert!(pb.time_s <= t);
    }
}

/// The counted races of [`race_plans`]: time, s, and the charge drawn by each checkpoint, C.
fn counted_races(
    sc: &Scenario,
    rules: &RaceRules,
    checkpoints: &[(usize, f64)],
) -> Vec<(f64, Vec<f64>)> {
    race_plans(sc)
        .iter()
        .filter_map(|p| {
            let (runs, out) = run_race(
                &sc.car,
                &sc.track,
                &sc.kernel(),
                &sc.car.params,
                &p.attack_strategies(),
                rules,
            );
            out.feasible().then(|| {
                (
                    out.total_time_s,
                    charge_at_checkpoints(sc, &runs, checkpoints),
                )
            })
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// The charge floors of fast races

use evlap::opt::bound::tighten::{TightenSettings, tightened_bound};

/// kv40's race under the rules at an 8 A cap on the 20 m grid, solved as `evlap optimise`
/// tightens (unrefined solves first), and the counted races of [`race_plans`].
#[allow(clippy::type_complexity)]
fn race_at_8_a() -> (
    Scenario,
    RaceRules,
    BoundSettings,
    BoundProblem,
    Vec<(f64, Vec<f64>)>,
) {
    let sc = common::shipped("kv40-race.toml");
    let rules = kv40_rules(&sc, AttackStart::Standing);
    let mut s = BoundSettings::for_race(&sc.car, &sc.sim, &rules, 8.0, 0.0);
    s.grid_step_m = 20.0;
    s.kkt_refinement = false;
    let root = BoundProblem::new(&sc.car, &sc.track, &s).unwrap();
    let races = counted_races(&sc, &rules, &root.checkpoints());
    assert!(races.len() >= 4, "only {} plans count", races.len());
    (sc, rules, s, root, races)
}

#[test]
fn every_counted_race_within_the_cap_draws_at_least_the_floors_and_the_tightening_tightens() {
    let (sc, _, _, root, races) = race_at_8_a();

    // A cap above some of the races: their charges must clear the floors it gives.
    let slowest = races.iter().map(|r| r.0).fold(0.0, f64::max);
    let fastest = races.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
    let plain = root.solve().unwrap().time_s().unwrap();
    let cap = 0.5 * (fastest + slowest);
    let wide = TightenSettings {
        trials: 1,
        rounds: 2,
        checkpoint_stride: 8,
        first_cap: cap / plain,
        until: None,
        stop_by: None,
    };
    let tb = tightened_bound(&sc.car, &sc.track, &root, &wide, &|_, _| {})
        .unwrap()
        .unwrap();
    eprintln!(
        "cap {cap:.1} s: bound {:.1} s, floors {:.0?}",
        tb.time_s, tb.floors_c
    );
    assert!(tb.floors_c.iter().any(|&f| f > 0.0), "no floor at all");
    let mut within = 0;
    for (t, q) in &races {
        assert!(
            tb.time_s <= *t,
            "bound {} s above a race of {t} s",
            tb.time_s
        );
        if *t <= cap {
            within += 1;
            for (c, (&qc, &f)) in q.iter().zip(&tb.floors_c).enumerate() {
                assert!(
                    qc >= f * (1.0 - 1e-6) - 1e-6,
                    "a race of {t} s drew {qc} C by checkpoint {c}, below its floor {f} C"
                );
            }
        }
    }
    assert!(within >= 1, "no race within the cap");

    // Near the bound the floors lift it.
    let near = TightenSettings {
        trials: 1,
        rounds: 1,
        checkpoint_stride: 8,
        first_cap: 1.03,
        until: None,
        stop_by: None,
    };
    let tb = tightened_bound(&sc.car, &sc.track, &root, &near, &|_, _| {})
        .unwrap()
        .unwrap();
    eprintln!(
        "tightened {:.1} s from {:.1} s",
        tb.time_s, tb.untightened_s
    );
    assert!(
        tb.time_s > tb.untightened_s * 1.005,
        "the floors did not tighten"
    );
    assert!(races.iter().all(|r| tb.time_s <= r.0));

    // A deadline already passed starts no trial: the untightened bound, from one solve.
    let late = TightenSettings {
        until: Some(std::time::Instant::now()),
        ..near
    };
    let tl = tightened_bound(&sc.car, &sc.track, &root, &late, &|_, _| {})
        .unwrap()
        .unwrap();
    assert_eq!((tl.solves, tl.time_s), (1, tb.untightened_s));

    // An end already passed stops every solve of the trial at once: no floor and no conclusion,
    // and the untightened bound stands.
    let stopped = TightenSettings {
        stop_by: Some(std::time::Instant::now()),
        ..near
    };
    let ts = tightened_bound(&sc.car, &sc.track, &root, &stopped, &|_, _| {})
        .unwrap()
        .unwrap();
    assert_eq!(ts.time_s, tb.untightened_s);
    assert!(ts.solves > 1, "{} solves", ts.solves);
}

/// Unrefined solves (refined again only when they do not end solved) end at the same tolerances:
/// the lap bound and a least charge agree with the refined solver's to the solver's gap.
#[test]
fn unrefined_solves_agree_with_refined_ones_to_the_tolerance() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = BoundSettings::for_lap(&sc.car, &sc.sim, &sc.start, false);
    s.grid_step_m = 20.0;
    let solve = |refine: bool| {
        let mut s = s.clone();
        s.kkt_refinement = refine;
        let p = BoundProblem::new(&sc.car, &sc.track, &s).unwrap();
        let r = p.solve().unwrap();
        assert_eq!(r.status, BoundStatus::Solved);
        let c = p.checkpoints().len() / 2;
        (
            r.time_s().unwrap(),
            p.least_checkpoint_charge_c(c).unwrap().unwrap(),
        )
    };
    let (t_ref, q_ref) = solve(true);
    let (t, q) = solve(false);
    eprintln!("refined {t_ref} s, {q_ref} C; unrefined {t} s, {q} C");
    let tol = 10.0 * evlap::opt::bound::SOLVER_GAP;
    assert!((t - t_ref).abs() <= tol * t_ref, "{t} against {t_ref} s");
    // The least charge's objective is small in the solver's units (0.1–1 on the race), so its
    // absolute gap of 1e-6 is up to about 1e-5 of it, on each of the two solves.
    assert!((q - q_ref).abs() <= 1e-3 * q_ref, "{q} against {q_ref} C");
}

// ---------------------------------------------------------------------------------------------
// The battery-aware floors in the convex program (the heat-aware piece of docs/dp_bound.md)

use evlap::opt::dp::bound::{BatteryBoundSettings, ChargeFloors, floored_bound, later_bounds};

#[test]
fn the_battery_floors_hold_for_counted_races_within_their_cap_and_the_floored_bound_is_below() {
    let (sc, rules, s, root, races) = race_at_8_a();
    let checkpoints = root.checkpoints();
    let fastest = races.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
    let slowest = races.iter().map(|r| r.0).fold(0.0, f64::max);

    // The later attacks' bounds lie below every counted race's later attacks.
    let later = later_bounds(&sc.car, &sc.track, &s);
    eprintln!("later attacks at least {later:.1?} s");
    assert!(later[0] > later[1] && later[1] > 0.0 && later[2] == 0.0);
    for p in race_plans(&sc) {
        let (_, out) = run_race(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &sc.car.params,
            &p.attack_strategies(),
            &rules,
        );
        if out.feasible() {
            for (a, &l) in later.iter().enumerate() {
                let t: f64 = out.attacks[a + 1..].iter().map(|x| x.lap_time_s).sum();
                assert!(
                    l <= t,
                    "attacks after {a}: bound {l} s above the race's {t} s"
                );
            }
        }
    }

    // Floors at caps above some of the races: every race within a cap clears them.
    let bs = BatteryBoundSettings {
        checkpoint_m: 100.0,
        speed_step_mps: 0.1,
        soc_step: 0.005,
        ..BatteryBoundSettings::default()
    };
    let floors = ChargeFloors::new(&sc.car, &sc.track, &s, &bs)
        .unwrap()
        .with_later(&later);
    let mut within = 0;
    for cap in [0.5 * (fastest + slowest), slowest] {
        let f = floors.prior(cap, &checkpoints).unwrap().unwrap();
        eprintln!("cap {cap:.1} s: floors {:.0?}", f);
        assert!(f.iter().any(|&x| x > 0.0), "no floor at all");
        for (t, q) in races.iter().filter(|r| r.0 <= cap) {
            within += 1;
            for (c, (&qc, &fc)) in q.iter().zip(&f).enumerate() {
                assert!(
                    qc >= fc - 1e-6,
                    "a race of {t} s drew {qc} C by checkpoint {c}, below its floor {fc} C"
                );
            }
        }
    }
    assert!(within >= 2, "no race within the caps");

    // The convex program with those floors: above the plain bound, below every race.
    let ts = TightenSettings {
        trials: 3,
        rounds: 0,
        ..TightenSettings::default()
    };
    let fb = floored_bound(&sc.car, &sc.track, &root, &ts, &bs, &|_, _| {})
        .unwrap()
        .unwrap();
    eprintln!(
        "floored {:.1} s from {:.1} s in {} solves (fastest race {fastest:.1} s)",
        fb.time_s, fb.untightened_s, fb.solves
    );
    assert!(fb.time_s > fb.untightened_s);
    assert!(fb.time_s <= fastest);
}
