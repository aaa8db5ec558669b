//! The car's uncertainty: sampled races, plant against controller, `evlap assess`, and the
//! validation of `[uncertainty]`.

mod common;

use evlap::model::plant::TemperatureModel;
use evlap::model::uncertainty::{Dist, Param, Uncertainty};
use evlap::opt::assess::{assess, replicate, sample_cars};
use evlap::opt::strategy::{AttackPlan, KnotProfile, RaceStrategy};
use evlap::sim::batch::StrategyBatch;
use evlap::sim::monte_carlo::run_sampled_races;
use evlap::sim::race::run_race;

/// A constant target and, optionally, a constant battery-current cap, in every attack.
fn constant_plan(sc: &evlap::io::Scenario, kmh: f64, cap_a: Option<f64>) -> RaceStrategy {
    let lap = sc.track.length_m;
    RaceStrategy {
        shift: sc.strategy.shift.clone(),
        target: KnotProfile {
            distance_m: vec![0.0, lap],
            values: vec![kmh / 3.6; 2],
        },
        current_cap: cap_a.map(|c| KnotProfile {
            distance_m: vec![0.0, lap],
            values: vec![c; 2],
        }),
        attacks: vec![AttackPlan::default(); sc.race.attacks],
    }
}

/// The plan's race on the nominal car (scalar simulator).
fn nominal_race(sc: &evlap::io::Scenario, plan: &RaceStrategy) -> evlap::sim::race::RaceOutcome {
    run_race(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        &plan.attack_strategies(),
        &sc.race,
    )
    .1
}

fn only(dists: Vec<(Param, Dist)>) -> Uncertainty {
    Uncertainty {
        dists,
        cell_to_cell_capacity_sd: 0.0,
        cell_to_cell_resistance_sd: 0.0,
        temperature: TemperatureModel {
            reference_c: 25.0,
            breaker_element_c: 105.0,
            cell_resistance_per_k: -0.005,
        },
    }
}

#[test]
fn a_car_sampled_with_no_spread_races_exactly_as_the_nominal_car() {
    let sc = common::shipped("kv40-race.toml");
    let plan = constant_plan(&sc, 50.0, Some(5.5));
    let m = sc.car.params.mass_kg;
    // Every parameter drawn, each with no spread at its nominal value: the plant path of the
    // kernel (the controller's own breaker model, the wind, the lag) gives the nominal bits.
    let u = only(vec![
        (
            Param::BreakerTripMultiple,
            Dist::Uniform {
                lo: sc.car.breaker.ultimate_trip_multiple,
                hi: sc.car.breaker.ultimate_trip_multiple,
            },
        ),
        (
            Param::MassKg,
            Dist::Normal {
                mean: m,
                sd: 0.0,
                lo: 1.0,
                hi: 1e4,
            },
        ),
        (Param::WindSpeedMps, Dist::Uniform { lo: 0.0, hi: 0.0 }),
        (
            Param::AmbientC,
            Dist::Triangular {
                lo: 25.0,
                mode: 25.0,
                hi: 25.0,
            },
        ),
    ]);
    let (_, cars) = sample_cars(&u, &sc.car, &sc.race, 7, 0, 3);
    let batches = replicate(&plan, sc.car.drivetrain.gears(), sc.race.attacks, 3).unwrap();
    let refs: Vec<&StrategyBatch> = batches.iter().collect();
    let (races, _) = run_sampled_races(&sc.car, &sc.track, &sc.kernel(), &cars, &refs, &sc.race);
    let nominal = nominal_race(&sc, &plan);
    assert!(nominal.attacks.len() == 3, "{nominal:?}");
    for r in &races {
        assert_eq!(r.outcome.attacks, nominal.attacks);
        assert_eq!(
            r.outcome.total_time_s.to_bits(),
            nominal.total_time_s.to_bits()
        );
    }
}

#[test]
fn a_plan_that_leans_on_the_limiter_trips_weak_breakers_in_assess() {
    // The controller's I2t limiter holds the nominal breaker (1.2x) at 89.5 % of its trip heat,
    // (I/I_rated)^2 = 0.895 x 1.44 = 1.29: a real breaker at 1.01-1.10x (k_u^2 <= 1.21) trips.
    let sc = common::shipped("kv40-race.toml");
    let plan = constant_plan(&sc, 60.0, Some(7.0));
    let nominal = nominal_race(&sc, &plan);
    assert!(nominal.attacks[0].finished(), "{nominal:?}");
    let weak = only(vec![(
        Param::BreakerTripMultiple,
        Dist::Uniform { lo: 1.01, hi: 1.10 },
    )]);
    let (a, rows) = assess(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.race,
        &weak,
        &plan,
        1,
        0,
        16,
        8,
        &|_| {},
    )
    .unwrap();
    assert_eq!(a.samples, 16);
    let trips: usize = a
        .failure_modes
        .iter()
        .filter(|(m, _)| m.ends_with("_breaker_tripped"))
        .map(|(_, c)| c)
        .sum();
    assert!(trips >= 12, "{:?}", a.failure_modes);
    assert!(a.p_count <= 0.25 && a.p_count_ci[1] < 0.5, "{a:?}");
    // Each trip happened at the real breaker's own trip heat, beyond the planning margin.
    for r in rows.iter().filter(|r| !r.race.outcome.feasible()) {
        assert!(r.race.max_breaker_heat >= 1.0 && !r.race.inside_margin);
    }
}

#[test]
fn assessing_is_the_same_in_chunks_and_on_one_or_two_threads() {
    let sc = common::shipped("kv40-race.toml");
    let u = sc.uncertainty.clone().expect("kv40 ships an uncertainty");
    let plan = constant_plan(&sc, 50.0, Some(5.8));
    let run = |chunk: usize| {
        assess(
            &sc.car,
            &sc.track,
            &sc.kernel(),
            &sc.race,
            &u,
            &plan,
            3,
            0,
            12,
            chunk,
            &|_| {},
        )
        .unwrap()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run(12));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| run(5));
    assert_eq!(one.0, two.0);
    assert_eq!(one.1, two.1);
}

#[test]
fn bad_uncertainty_is_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let base = common::shipped_text_absolute("kv40-race.toml");
    let cases = [
        (
            "mass_kg = { dist = \"normal\", sd = 1.0, min = 82.0, max = 89.0 }",
            "mass_kg = { dist = \"normal\", sd = -1.0 }",
            "uncertainty.mass_kg.sd",
        ),
        (
            "mass_kg = { dist = \"normal\", sd = 1.0, min = 82.0, max = 89.0 }",
            "mass_kg = { dist = \"uniform\", min = 90.0, max = 80.0 }",
            "uncertainty.mass_kg.min",
        ),
        (
            "initial_soc = { dist = \"triangular\", min = 0.95, mode = 1.0, max = 1.0 }",
            "initial_soc = { dist = \"uniform\", min = 0.9, max = 1.1 }",
            "uncertainty.initial_soc.max",
        ),
        (
            "mass_kg = { dist = \"normal\", sd = 1.0, min = 82.0, max = 89.0 }",
            "mass_kg = { dist = \"lognormal\", sd = 1.0 }",
            "uncertainty.mass_kg.dist",
        ),
        (
            "mass_kg = { dist = \"normal\", sd = 1.0, min = 82.0, max = 89.0 }",
            "wheel_mass_kg = { dist = \"normal\", sd = 1.0 }",
            "wheel_mass_kg",
        ),
    ];
    for (k, (from, to, field)) in cases.iter().enumerate() {
        assert!(base.contains(from), "{from}");
        let path = common::write(dir.path(), &format!("bad{k}.toml"), &base.replace(from, to));
        let (code, _, err) = common::evlap(&[
            "assess",
            path.to_str().unwrap(),
            "--strategy",
            "no-such-file.toml",
        ]);
        assert_eq!(code, 2, "{to}: {err}");
        assert!(err.contains(field), "{to}: {err}");
    }
}

/// `evlap optimise --robust` on kv40-race with the shipped uncertainty, with small budgets: the
/// robust plan's P(count) out of sample is above the deterministic optimum's, with the Wilson
/// intervals apart, both on the command's own fresh cars (indices from 2⁴⁰) and on cars of
/// another seed. Measured (debug build, these budgets): seeds 1, 2, 3 give 18.8 / 17.8 / 17.3 %
/// against 97.5 / 94.5 / 100 % on 2000 cars; seed 2's plans on 400 cars of seed 77: 14.5 %
/// (11.4–18.3 %) against 92.5 % (89.5–94.7 %).
#[test]
fn the_robust_plan_counts_more_often_than_the_deterministic_one_out_of_sample() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (code, stdout, stderr) = common::evlap(&[
        "optimise",
        "scenarios/kv40-race.toml",
        "--seed",
        "2",
        "--evals",
        "100",
        "--bound-solves",
        "1",
        "--robust",
        "--samples",
        "8",
        "--robust-evals",
        "64",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let ci = |v: &serde_json::Value| -> [f64; 2] { serde_json::from_value(v.clone()).unwrap() };
    let r = &summary["robust"];
    let (det, rob) = (
        ci(&r["deterministic"]["p_count_ci"]),
        ci(&r["robust"]["p_count_ci"]),
    );
    assert!(
        rob[0] > det[1],
        "robust {rob:?} against deterministic {det:?}"
    );
    assert!(rob[0] > 0.8, "robust {rob:?}");
    // Fresh cars of another seed, through `evlap assess`.
    let assessed = |plan: &str| -> [f64; 2] {
        let (code, stdout, stderr) = common::evlap(&[
            "assess",
            "scenarios/kv40-race.toml",
            "--strategy",
            out.join(plan).to_str().unwrap(),
            "--samples",
            "300",
            "--seed",
            "77",
            "--json",
            "--no-plots",
            "--out",
            dir.path().join(plan).to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{stderr}");
        let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(j["samples"], 300);
        ci(&j["p_count_ci"])
    };
    let (det, rob) = (
        assessed("best_strategy.toml"),
        assessed("robust_strategy.toml"),
    );
    assert!(
        rob[0] > det[1],
        "seed 77: robust {rob:?} against deterministic {det:?}"
    );
}

/// The driver's reaction delay τ is a first-order lag on the current demand, `τ ḋ = u − d`,
/// stepped by backward Euler (`d ← d + (u − d)·h/(τ + h)`). From a standing start the PID's
/// demand `u` sits at its maximum, so the lagged demand is `u (1 − (1 + h/τ)⁻ⁿ)` after `n`
/// steps exactly, and within `h/τ` of the continuous `u (1 − e^(−t/τ))`; a delay of 0 leaves the
/// demand as the nominal car's, bit for bit.
#[test]
fn the_reaction_delay_lags_the_demand_as_a_first_order_lag() {
    use evlap::model::plant::{Plant, PlantLane};
    use evlap::sim::step::{Lane, LaneState, step};
    let sc = common::shipped("kv40-race.toml");
    let kernel = sc.kernel();
    let h = kernel.dt_s;
    let start = evlap::sim::LapStart {
        speed_mps: 0.0,
        ..sc.start
    };
    let strategy = sc.strategy_at_kmh(60.0);
    let lane_with = |tau_s: f64| {
        let mut lane = Lane::new(&sc.car, &sc.car.params);
        let plant = Plant {
            reaction_delay_s: tau_s,
            ..Plant::nominal(&sc.car)
        };
        lane.plant = Some(PlantLane::new(&plant, h));
        lane
    };
    let demands = |lane: &Lane, n: usize| -> Vec<f64> {
        let mut st = LaneState::start(&sc.car, &strategy, &start);
        (0..n)
            .map(|_| step(&sc.car, &sc.track, &kernel, lane, &strategy, &mut st).demand_a)
            .collect()
    };
    let tau = 0.5;
    let n = (3.0 * tau / h).ceil() as usize;
    let nominal = demands(&Lane::new(&sc.car, &sc.car.params), n);
    let u = sc.car.driver.max_current_a;
    assert!(
        nominal.iter().all(|&d| d == u),
        "saturated from standstill: {nominal:?}"
    );
    let zero = demands(&lane_with(0.0), n);
    assert!(
        zero.iter()
            .zip(&nominal)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    let lagged = demands(&lane_with(tau), n);
    for (k, d) in lagged.iter().enumerate() {
        let steps = (k + 1) as f64;
        let discrete = u * (1.0 - (1.0 + h / tau).powf(-steps));
        assert!(
            (d - discrete).abs() <= 1e-9 * u,
            "step {k}: {d} against {discrete}"
        );
        let continuous = u * (1.0 - (-steps * h / tau).exp());
        assert!(
            (d - continuous).abs() <= u * h / tau,
            "step {k}: {d} against {continuous}"
        );
    }
    // After τ the demand has come 1 − e⁻¹ ≈ 63 % of the way.
    let at_tau = lagged[(tau / h).round() as usize - 1] / u;
    assert!((at_tau - (1.0 - (-1.0f64).exp())).abs() < 0.03, "{at_tau}");
}
