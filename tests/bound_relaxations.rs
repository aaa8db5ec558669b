//! The bound's relaxed car and grid on the shipped kv40 car: the limits it takes from the motor,
//! controller and battery (each against the model it relaxes), and the road work and speed
//! ceiling of the grid.

mod common;

use evlap::io::Scenario;
use evlap::model::motor::RPM_TO_RAD_PER_S;
use evlap::model::track::Track;
use evlap::opt::bound::{BoundStart, Grid, RelaxedCar};

#[test]
fn road_work_is_exact_without_lag_and_below_it_with_lag() {
    let sc = common::shipped("kv40-race.toml");
    let mut s = common::lap_settings(&sc);
    s.sim_dt_s = 0.0;
    let rc = RelaxedCar::new(&sc.car, &s).unwrap();
    let exact = Grid::new(&sc.track, &rc, &s);
    // Exact: Σ over the profile's pieces of m g (C_rr cos θ + sin θ) Δs.
    let nodes = sc.track.nodes_m();
    let want: f64 = nodes
        .windows(2)
        .map(|w| rc.road_n(sc.track.at(0.5 * (w[0] + w[1])).sin_grade) * (w[1] - w[0]))
        .sum();
    let got: f64 = exact.segments.iter().map(|g| g.road_work_j).sum();
    assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
    s.sim_dt_s = 0.05;
    let lagged = Grid::new(&sc.track, &rc, &s);
    let got_lag: f64 = lagged.segments.iter().map(|g| g.road_work_j).sum();
    assert!(got_lag < want);
    // The lag costs at most the rises of the road force over one step's length.
    let rises: f64 = (1..nodes.len() - 1)
        .map(|k| {
            let f = |x: f64| rc.road_n(sc.track.at(x).sin_grade);
            (f(nodes[k] + 1e-6) - f(nodes[k] - 1e-6)).max(0.0)
        })
        .sum();
    assert!(want - got_lag <= rises * lagged.lag_m * (1.0 + 1e-9));
    for (a, b) in exact.segments.iter().zip(&lagged.segments) {
        assert!(b.road_work_j <= a.road_work_j + 1e-9);
    }
}

#[test]
fn ceiling_holds_the_steady_speed_and_bounds_the_power_limited_start() {
    let sc = common::shipped("kv40-race.toml");
    let track = Track::flat(2000.0);
    let mut s = common::lap_settings(&sc);
    s.sim_dt_s = 0.0;
    let mut rc = RelaxedCar::new(&sc.car, &s).unwrap();
    // Steady speed: tractive force = drag + rolling.
    let surplus = |v: f64| rc.max_tractive_force_at_n(v) - rc.aero_n(v) - rc.road_n(0.0);
    let (mut lo, mut hi) = (1.0, 60.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if surplus(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let v_s = 0.5 * (lo + hi);
    s.start = BoundStart::Flying { speed_mps: v_s };
    let g = Grid::new(&track, &rc, &s);
    for x in [10.0, 500.0, 1999.0] {
        let v = g.speed_ceiling_mps(x);
        assert!(
            v >= v_s * (1.0 - 1e-9) && v <= v_s * (1.0 + 1e-6),
            "{v} vs {v_s}"
        );
    }
    // Lossless, from rest: the ceiling is at or above the ODE d(v²)/ds = 2 F(v)/m, close.
    rc.drag_n_per_mps2 = 0.0;
    rc.rolling_resistance = 0.0;
    s.start = BoundStart::Standing;
    let g = Grid::new(&track, &rc, &s);
    let (mut x, mut v) = (0.0f64, 0.0f64);
    let dt = 1e-3;
    while x < 1000.0 {
        let a = rc.max_tractive_force_at_n(v) / rc.effective_mass_kg;
        v += a * dt;
        x += v * dt;
    }
    let c = g.speed_ceiling_mps(x);
    assert!(c >= v, "ceiling {c} below the car {v} at {x} m");
    assert!(c <= v * 1.01, "ceiling {c} far above the car {v} at {x} m");
}

fn kv40() -> (Scenario, RelaxedCar) {
    let sc = common::shipped("kv40-race.toml");
    let rc = RelaxedCar::new(&sc.car, &common::lap_settings(&sc)).unwrap();
    (sc, rc)
}

#[test]
fn torque_per_amp_is_the_pulse_envelope_of_the_dc_model() {
    let (_, rc) = kv40();
    // maxon RE 65: K_t 0.123, I₀ 0.289; the limit is min(controller 20 A, driver 20 A).
    let want = 0.123 * (1.0 - 0.289 / 20.0);
    assert!((rc.torque_per_amp_nm_per_a - want).abs() < 1e-12);
    assert!((rc.max_motor_torque_nm - 0.123 * (20.0 - 0.289)).abs() < 1e-12);
    // The affine bound of the DC map is the DC model itself.
    assert!((rc.torque_slope_nm_per_a - 0.123).abs() < 1e-9);
    assert!((rc.friction_current_a - 0.289).abs() < 1e-9);
}

#[test]
fn freewheeling_draws_at_most_the_off_current() {
    let (sc, rc) = kv40();
    // The DC map gives no torque up to I₀ = 0.289 A at every speed; through the controller
    // that is at most I₀/η_c from the battery.
    assert!((rc.off_current_a - 0.289 / 0.95).abs() < 1e-9);
    let car = &sc.car;
    for soc in [0.2, 0.6, 1.0] {
        let pack = car.battery.pack_at(soc);
        for rpm in [500.0, 2000.0, 3500.0] {
            let omega = rpm * RPM_TO_RAD_PER_S;
            let e = car.controller.deliver(&car.motor, &pack, 0.28, omega, 5.0);
            assert!(car.motor.torque_map.eval(e.motor_current_a, rpm) <= 0.0);
            assert!(e.battery_current_a > 0.0);
            assert!(
                e.battery_current_a <= rc.off_current_a,
                "{soc} {rpm}: {e:?}"
            );
        }
    }
}

#[test]
fn power_limit_is_the_most_favourable_over_soc() {
    let (sc, rc) = kv40();
    let pack = sc.car.battery.pack_at(1.0);
    assert!((rc.ocv_max_v - pack.ocv_v).abs() < 1e-12);
    for soc in [0.0, 0.3, 0.5, 0.9, 1.0] {
        let p = sc.car.battery.pack_at(soc);
        assert!(p.resistance_ohm >= rc.resistance_min_ohm - 1e-12);
        assert!(p.power_at_current_w(5.0) <= rc.battery_power_max_w + 1e-9);
    }
}

#[test]
fn ocv_integral_is_concave_above_the_true_integral_and_its_tangents_are_above_it() {
    let (sc, rc) = kv40();
    let bat = &sc.car.battery;
    let n = 400;
    let mut prev_slope = f64::INFINITY;
    for k in 1..=n {
        let q = rc.charge_available_c * k as f64 / n as f64;
        // True ∫ V_oc over [1 − Q/C, 1] by a fine midpoint rule.
        let lo = 1.0 - q / rc.capacity_c;
        let m = 2000;
        let truth: f64 = (0..m)
            .map(|i| {
                bat.pack_at(lo + (i as f64 + 0.5) * (1.0 - lo) / m as f64)
                    .ocv_v
            })
            .sum::<f64>()
            * (1.0 - lo)
            / m as f64
            * rc.capacity_c;
        let hat = rc.ocv_integral_j(q);
        assert!(
            hat >= truth * (1.0 - 1e-6),
            "Φ̂ {hat} below Φ {truth} at {q} C"
        );
        let slope = rc.ocv_integral_j(q) - rc.ocv_integral_j(q - rc.charge_available_c / n as f64);
        assert!(slope <= prev_slope + 1e-6, "Φ̂ not concave at {q} C");
        prev_slope = slope;
        for &(qk, phik, dk) in &rc.ocv_tangents() {
            assert!(
                phik + dk * (q - qk) >= hat - 1e-6,
                "tangent at {qk} C below Φ̂"
            );
        }
    }
    assert!((rc.ocv_integral_j(rc.charge_available_c) - rc.energy_available_j).abs() < 1e-6);
}

#[test]
fn cutoff_lines_lie_above_the_current_the_pack_gives_at_the_cut_off_and_touch_it_at_the_start() {
    let (sc, _) = kv40();
    let bat = &sc.car.battery;
    // The race's reserve, so that the allowance ends where the cut-off current is small.
    let mut s = common::lap_settings(&sc);
    s.soc_reserve = 0.05;
    let rc = RelaxedCar::new(&sc.car, &s).unwrap();
    // kv40's controller cuts back at 40.2 V, above the 40.0 V cut-off: no step's current
    // takes the pack below the cutback.
    assert_eq!(sc.car.controller.undervoltage_limit_v, Some(40.2));
    assert_eq!(rc.cutoff_voltage_v, 40.2);
    let true_cap = |q: f64| {
        let p = bat.pack_at(rc.initial_soc - q / rc.capacity_c);
        (p.ocv_v - rc.cutoff_voltage_v) / p.resistance_ohm
    };
    for from in [0.0, 1500.0, 3500.0, 5500.0] {
        let lines = rc.cutoff_lines(from, f64::INFINITY, 4, 0.0);
        assert!(!lines.is_empty(), "no line from {from} C");
        for &(alpha, beta) in &lines {
            assert!(beta > 0.0);
            for k in 0..=5000 {
                let q = from + (rc.charge_available_c - from) * k as f64 / 5000.0;
                assert!(
                    alpha - beta * q >= true_cap(q) - 1e-9,
                    "line ({alpha}, {beta}) below the cut-off current at {q} C"
                );
            }
        }
        // The first line starts at the upper envelope: within 1 % of the largest cut-off
        // current at or beyond `from`.
        let envelope = (0..=5000)
            .map(|k| true_cap(from + (rc.charge_available_c - from) * k as f64 / 5000.0))
            .fold(f64::NEG_INFINITY, f64::max);
        let at_from = lines[0].0 - lines[0].1 * from;
        assert!(
            at_from <= envelope * 1.01 && at_from >= envelope - 1e-9,
            "from {from} C: line {at_from} A, envelope {envelope} A"
        );
    }
    // On kv40 the cutback's current falls from about 11 A when full to about 2.9 A at 10 %
    // ((56.4 − 40.2)/1.47 and (47.4 − 40.2)/2.48).
    assert!((true_cap(0.0) - 11.02).abs() < 0.01);
    assert!((true_cap(0.9 * rc.capacity_c) - 2.91).abs() < 0.01);
}
