//! The dynamic programme against closed forms (steady speed on the flat and on a climb) and
//! against simulated races.

mod common;

use evlap::model::Car;
use evlap::model::profile::Profile;
use evlap::model::track::Track;
use evlap::opt::dp::export::{ExportSettings, to_strategy};
use evlap::opt::dp::seed::seed_settings;
use evlap::opt::dp::{DpSettings, solve_lap};
use evlap::sim::race::run_race;

use common::{full_force_n, stiff_pack_car};

/// The closed form: the speed at which the best full force balances the road load on a grade of
/// sine `sin`, by bisection.
fn steady_speed_mps(car: &Car, sin: f64) -> f64 {
    let p = &car.params;
    let load = |v: f64| {
        0.5 * car.env.air_density_kgpm3 * p.drag_area_m2 * v * v
            + p.rolling_resistance * p.mass_kg * car.env.gravity_mps2 * (1.0 - sin * sin).sqrt()
            + p.mass_kg * car.env.gravity_mps2 * sin
    };
    let (mut lo, mut hi) = (1.0, 29.0);
    assert!(full_force_n(car, lo) > load(lo) && full_force_n(car, hi) < load(hi));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if full_force_n(car, mid) > load(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn settings(car: &Car, start_speed_mps: f64) -> DpSettings {
    let mut s = DpSettings::new(car, 1.0, 0.05);
    s.cap_a = 5.0;
    s.start_speed_mps = start_speed_mps;
    s.speed_step_mps = 0.1;
    s.max_iterations = 1;
    s
}

#[test]
fn flat_lap_from_the_steady_speed_takes_distance_over_speed() {
    let car = stiff_pack_car();
    let v = steady_speed_mps(&car, 0.0);
    let track = Track::flat(400.0);
    let sol = solve_lap(&car, &track, &settings(&car, v)).unwrap();
    let want = 400.0 / v;
    eprintln!(
        "flat: steady {v:.4} m/s, DP {:.4} s, closed form {want:.4} s",
        sol.time_s
    );
    assert!((sol.time_s - want).abs() / want < 1e-3);
    // Full power all the way: the cap binds on every stage.
    assert!(
        sol.stages
            .iter()
            .all(|s| (s.battery_current_a - 5.0).abs() < 1e-9)
    );
}

#[test]
fn climb_from_its_steady_speed_takes_distance_over_speed() {
    let car = stiff_pack_car();
    let sin = 0.03;
    let v = steady_speed_mps(&car, sin);
    // 400 m at 3 %, then the loop closes down a steep 20 m.
    let track = Track::closed_loop(vec![0.0, 400.0], vec![0.0, 12.0], 420.0).unwrap();
    let sol = solve_lap(&car, &track, &settings(&car, v)).unwrap();
    let top = sol
        .stages
        .iter()
        .find(|s| (s.distance_m - 400.0).abs() < 1e-9)
        .expect("a stage starts at the crest");
    let want = 400.0 / v;
    eprintln!(
        "climb: steady {v:.4} m/s, DP {:.4} s to the crest, closed form {want:.4} s",
        top.time_s
    );
    assert!((top.time_s - want).abs() / want < 1e-3);
    assert!((top.speed_mps - v).abs() < 1e-3 * v);
}

#[test]
fn the_free_shift_dp_is_not_slower_than_simulated_races_and_its_strategy_races() {
    // Kv40 race car, one standing lap, cap 5 A: the DP relaxes the simulator's shift rules (any
    // gear at any time, no pause), so every race the simulator drives at that cap is slower.
    let sc = common::shipped("kv40-race.toml");
    let mut s = seed_settings(&sc.car, 1.0, sc.sim.dt_s);
    s.cap_a = 5.0;
    s.max_iterations = 1;
    let sol = solve_lap(&sc.car, &sc.track, &s).unwrap();
    let rules = sc.lap_rules();
    let race = |st: &[evlap::sim::Strategy<evlap::model::shift::ThresholdShift>]| {
        run_race(&sc.car, &sc.track, &sc.kernel(), &sc.car.params, st, &rules).1
    };
    let exported = to_strategy(
        &sol,
        sc.track.length_m,
        &sc.strategy.shift,
        1,
        &ExportSettings::default(),
    );
    let raced = race(&exported.attack_strategies());
    eprintln!(
        "kv40 lap: DP {:.2} s, its strategy raced {:.2} s",
        sol.time_s, raced.total_time_s
    );
    assert!(raced.feasible(), "{raced:?}");
    assert!(raced.attacks[0].max_battery_current_a <= 5.0 + 1e-9);
    assert!(sol.time_s <= raced.total_time_s);
    for kmh in [40.0, 50.0, 60.0] {
        let mut st = sc.strategy_at_kmh(kmh);
        st.battery_current_cap_a = Some(Profile::Constant(5.0));
        let o = race(&[st]);
        eprintln!("  constant {kmh} km/h: {:.2} s", o.total_time_s);
        assert!(o.feasible());
        assert!(sol.time_s < o.total_time_s);
    }
}

#[test]
fn dp_rejects_bad_flags_with_exit_code_2() {
    let (code, _, err) = common::evlap(&["dp", "scenarios/kv40-race.toml", "--grid-m", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--grid-m"), "{err}");
}

// ---- The DP with the scenario's shift rules ----

use evlap::opt::dp::{ShiftRules, solve_lap_with_rules};

/// A 600 m loop from a standing start: flat, a 4 % climb of 200 m, and down again.
fn hill_track() -> Track {
    Track::closed_loop(vec![0.0, 150.0, 350.0], vec![0.0, 0.0, 8.0], 600.0).unwrap()
}

fn rules(car: &Car) -> ShiftRules {
    ShiftRules::from_timing(&car.shift_timing)
}

#[test]
fn rules_dp_on_the_flat_from_its_steady_speed_takes_distance_over_speed() {
    // The best gear at the steady speed is chosen at the start; no shift is needed.
    let car = stiff_pack_car();
    let v = steady_speed_mps(&car, 0.0);
    let track = Track::flat(400.0);
    let sol = solve_lap_with_rules(&car, &track, &settings(&car, v), &rules(&car)).unwrap();
    let want = 400.0 / v;
    eprintln!(
        "rules, flat: DP {:.4} s, closed form {want:.4} s",
        sol.solution.time_s
    );
    assert!((sol.solution.time_s - want).abs() / want < 1e-3);
    assert!(sol.shifts.is_empty(), "{:?}", sol.shifts);
}

#[test]
fn rules_dp_is_never_faster_than_the_free_dp_and_jumps_help() {
    let car = common::shipped("kv40-race.toml").car;
    let track = hill_track();
    let mut s = settings(&car, 0.0);
    s.stage_m = 2.5;
    s.speed_step_mps = 0.2;
    s.levels = 10;
    s.max_iterations = 3;
    let free = solve_lap(&car, &track, &s).unwrap();
    let one = solve_lap_with_rules(&car, &track, &s, &rules(&car)).unwrap();
    let mut r = rules(&car);
    r.max_step_gears = 7;
    let jumps = solve_lap_with_rules(&car, &track, &s, &r).unwrap();
    // No pause and no interval: the rules cost nothing (but the piece after a shift's node).
    r.pause_s = 0.0;
    r.min_interval_s = 0.0;
    let none = solve_lap_with_rules(&car, &track, &s, &r).unwrap();
    eprintln!(
        "hill: free {:.3} s, rules {:.3} s ({} shifts), jumps {:.3} s ({} shifts), no pause {:.3} s",
        free.time_s,
        one.solution.time_s,
        one.shifts.len(),
        jumps.solution.time_s,
        jumps.shifts.len(),
        none.solution.time_s
    );
    assert!(free.time_s <= jumps.solution.time_s);
    assert!(jumps.solution.time_s <= one.solution.time_s + 1e-3);
    assert!(
        (none.solution.time_s - free.time_s).abs()
            < 0.05 * (one.solution.time_s - free.time_s).max(0.2)
    );
    // One gear at a time, at least a second apart, and no jump beyond the rule.
    for w in one.shifts.windows(2) {
        assert!(w[1].time_s - w[0].time_s >= car.shift_timing.min_interval_s - 1e-9);
    }
    assert!(one.shifts.iter().all(|x| x.from.abs_diff(x.to) == 1));
    assert!(jumps.shifts.iter().any(|x| x.from.abs_diff(x.to) > 1));
}

#[test]
fn refining_the_rules_dp_grid_moves_it_toward_a_limit() {
    let car = common::shipped("kv40-race.toml").car;
    let track = hill_track();
    let t: Vec<f64> = [4.0, 2.0, 1.0]
        .iter()
        .map(|&h| {
            let mut s = settings(&car, 0.0);
            s.stage_m = h;
            s.speed_step_mps = 0.2;
            s.levels = 10;
            s.max_iterations = 2;
            solve_lap_with_rules(&car, &track, &s, &rules(&car))
                .unwrap()
                .solution
                .time_s
        })
        .collect();
    eprintln!("hill, rules, stages 4/2/1 m: {t:?}");
    assert!((t[2] - t[1]).abs() < (t[1] - t[0]).abs());
}

// ---- Gear jumps and the DP's seeds ----

/// Gear changes of a lap's trace: (time, from, to), 1-based.
fn gear_changes(run: &evlap::sim::LapRun) -> Vec<(f64, u32, u32)> {
    let t = &run.trace;
    (1..t.gear.len())
        .filter(|&i| t.gear[i] != t.gear[i - 1])
        .map(|i| (t.time_s[i], t.gear[i - 1], t.gear[i]))
        .collect()
}

#[test]
fn a_race_with_gear_jumps_shifts_several_gears_at_once_within_the_timing_rules() {
    // The scenario's thresholds, and a section that holds the first gear from 1000 m to 1100 m
    // (as the DP's exported strategies hold their gears): one gear at a time steps down into it.
    let mut sc = common::shipped("kv40-race.toml");
    let mut strategy = sc.strategy_at_kmh(60.0);
    strategy
        .shift
        .sections
        .push(evlap::model::shift::ShiftSection {
            start_m: 1000.0,
            end_m: 1100.0,
            rule: evlap::model::shift::SectionRule {
                up_rpm: 3000.0,
                down_rpm: 1500.0,
                max_gear: 0,
            },
        });
    let start = sc.start;
    let one = common::run(&sc, &strategy, &start);
    sc.car.shift_timing.max_gears_per_shift = 8;
    let jumps = common::run(&sc, &strategy, &start);
    let (c1, cj) = (gear_changes(&one), gear_changes(&jumps));
    eprintln!(
        "kv40 lap at 60 km/h: one gear at a time {:.2} s ({} shifts), jumps {:.2} s ({} shifts)",
        one.summary.lap_time_s,
        c1.len(),
        jumps.summary.lap_time_s,
        cj.len()
    );
    assert!(c1.iter().all(|c| c.1.abs_diff(c.2) == 1));
    assert!(cj.iter().any(|c| c.1.abs_diff(c.2) > 1), "{cj:?}");
    assert!(cj.len() < c1.len());
    for w in cj.windows(2) {
        assert!(w[1].0 - w[0].0 >= sc.car.shift_timing.min_interval_s - 1e-9);
    }
}

#[test]
fn the_scenario_key_for_gear_jumps_is_range_checked() {
    let dir = tempfile::tempdir().unwrap();
    let text = common::shipped_text_absolute("kv40-race.toml").replace(
        "duration_s = 0.3",
        "max_gears_per_shift = 0\nduration_s = 0.3",
    );
    let p = common::write(dir.path(), "bad.toml", &text);
    let (code, _, err) = common::evlap(&["check", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("shift.max_gears_per_shift"), "{err}");
}

#[test]
fn the_dp_seeds_race_in_the_search_space_and_count() {
    let sc = common::shipped("kv40-race.toml");
    let track = hill_track();
    let seeds =
        evlap::opt::dp::seed::dp_seeds(&sc.car, &track, &sc.strategy.shift, 1, 1.0, 0.05).unwrap();
    assert_eq!(seeds.len(), evlap::opt::dp::seed::SEED_CAP_FACTORS.len());
    let rules = sc.lap_rules();
    let space = evlap::opt::strategy::default_space(
        &sc.car,
        track.length_m,
        1,
        24,
        12,
        evlap::opt::strategy::ShiftSpace::Fixed(sc.strategy.shift.clone()),
    );
    for s in &seeds {
        let decoded = space.decode(&space.encode(s));
        let (_, o) = run_race(
            &sc.car,
            &track,
            &sc.kernel(),
            &sc.car.params,
            &decoded.attack_strategies(),
            &rules,
        );
        eprintln!("seed on the hill: {:.2} s", o.total_time_s);
        assert!(o.feasible(), "{o:?}");
    }
}

// ---- The race DP (evlap::opt::dp::race) ----

use evlap::opt::dp::race::{PriceSearch, RaceDp, RaceDpSettings, RacePrices, solve_attacks};

/// A small race: three standing attacks of the 600 m hill loop on a pack of 0.3 A·h (three
/// attacks at the full cap would need more than the 95 % above the reserve), the race rules of
/// kv40-race (rests, reserve 5 %, no trip, 90 % heat), the search's 9.2 A cap.
fn small_race() -> (Car, Track, evlap::sim::race::RaceRules, RaceDpSettings) {
    let sc = common::shipped("kv40-race.toml");
    let mut car = sc.car.clone();
    car.params.cell_capacity_ah = 0.3;
    let mut dp = seed_settings(&car, 1.0, sc.sim.dt_s);
    dp.cap_a = 9.2;
    let settings = RaceDpSettings {
        dp,
        shift_rules: None,
        export: ExportSettings::default(),
        search: PriceSearch {
            charge_s_per_ah: vec![100.0, 400.0, 1600.0],
            heat_s_per_k2s: vec![0.05, 0.2],
            max_trials: 14,
            ..PriceSearch::default()
        },
    };
    (car, hill_track(), sc.race, settings)
}

#[test]
fn the_race_dp_counts_where_the_unpriced_race_runs_out() {
    let (car, track, race, settings) = small_race();
    let kernel = evlap::sim::Kernel::new(&car, &track, common::shipped("kv40-race.toml").sim);
    let base = common::shipped("kv40-race.toml").strategy.shift;
    let dp = RaceDp {
        car: &car,
        track: &track,
        kernel: &kernel,
        race: &race,
        base: &base,
        settings: &settings,
    };
    // Unpriced: every attack at the fastest, and the race does not count (the chain runs out,
    // or its race ends below the reserve or with a hot breaker).
    let unpriced = dp.trial(RacePrices::default());
    let counts = unpriced.as_ref().is_ok_and(|t| t.exact_outcome.feasible());
    eprintln!(
        "unpriced: {:?}",
        unpriced
            .as_ref()
            .map(|t| (t.exact_outcome.total_time_s, t.exact_outcome.violation))
    );
    assert!(!counts, "the unpriced race should not count");
    let found = dp.search(&|_, _| {});
    let best = found.best.expect("a priced race counts");
    eprintln!(
        "race DP: {:?}, raced {:.2} s ({:?}), file {:.2} s",
        best.prices,
        best.exact_outcome.total_time_s,
        best.exact_outcome
            .attacks
            .iter()
            .map(|a| a.lap_time_s)
            .collect::<Vec<_>>(),
        best.outcome.total_time_s
    );
    assert!(best.exact_outcome.feasible());
    assert_eq!(best.exact_outcome.attacks.len(), 3);
    // The one strategy file holds every attack's own strategy: it races the same race.
    assert_eq!(best.outcome.total_time_s, best.exact_outcome.total_time_s);
    for (a, b) in best.outcome.attacks.iter().zip(&best.exact_outcome.attacks) {
        assert_eq!(a.lap_time_s, b.lap_time_s);
    }
    assert!(best.exact_outcome.soc_end() >= race.soc_reserve);
    assert!(best.prices.charge_s_per_ah > 0.0);

    // Never below the lower bound of the same race at the same cap (the convex bound and the
    // battery-aware bound, of which the reported bound is the best).
    let sim = common::shipped("kv40-race.toml").sim;
    let mut bs = evlap::opt::bound::BoundSettings::for_race(&car, &sim, &race, 9.2, 30.0);
    bs.grid_step_m = 10.0;
    let convex = evlap::opt::bound::bound(&car, &track, &bs)
        .unwrap()
        .solution
        .expect("the bound solves")
        .total_time_s;
    eprintln!("bound {convex:.2} s");
    assert!(convex <= best.exact_outcome.total_time_s);
    assert!(convex <= best.outcome.total_time_s || !best.outcome.feasible());
    for t in &found.trials {
        if t.counts {
            assert!(convex <= t.raced_time_s, "{t:?} below the bound {convex}");
        }
    }
}

#[test]
fn a_higher_charge_price_never_draws_more_charge() {
    let (car, track, race, settings) = small_race();
    let mut last = f64::INFINITY;
    for q in [0.0, 200.0, 800.0, 3200.0] {
        let p = RacePrices {
            charge_s_per_ah: q,
            heat_s_per_k2s: 0.05,
            tilt: 0.0,
        };
        // The first attack alone (from a full pack): the chain of three may run out unpriced.
        let one = evlap::sim::race::RaceRules { attacks: 1, ..race };
        let a = &solve_attacks(&car, &track, &one, &settings, p).unwrap()[0];
        eprintln!("λq {q}: {:.2} s, {:.2} C", a.time_s, a.charge_c);
        assert!(
            a.charge_c <= last + 1e-9,
            "λq {q}: {} C after {last} C",
            a.charge_c
        );
        last = a.charge_c;
    }
}

#[test]
fn the_race_dp_exits_1_when_no_race_counts() {
    // A reserve of 90 %: three attacks never keep it, so no trial's race counts. A coarse grid
    // (20 m × 0.5 m/s, 4 levels, one SOC pass) keeps it cheap.
    let dir = tempfile::tempdir().unwrap();
    let text = common::shipped_text_absolute("kv40-race.toml")
        .replace("soc_reserve = 0.05", "soc_reserve = 0.9");
    assert!(text.contains("soc_reserve = 0.9"));
    let p = common::write(dir.path(), "reserve.toml", &text);
    let coarse = [
        "--grid-m",
        "20",
        "--speed-step-mps",
        "0.5",
        "--levels",
        "4",
        "--iterations",
        "1",
    ];
    let out = dir.path().join("search");
    let mut args = vec![
        "dp",
        p.to_str().unwrap(),
        "--race",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(coarse);
    let (code, stdout, err) = common::evlap(&args);
    assert_eq!(code, 1, "{stdout}\n{err}");
    assert!(err.contains("no race that counts"), "{err}");
    let json = std::fs::read_to_string(out.join("race_dp.json")).unwrap();
    assert!(json.contains("\"raced_feasible\": false"), "{json}");

    // One price set whose race does not count: exit 1 too, after writing its results.
    let out = dir.path().join("one");
    let mut args = vec![
        "dp",
        p.to_str().unwrap(),
        "--race",
        "--charge-price",
        "400",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(coarse);
    let (code, stdout, err) = common::evlap(&args);
    assert_eq!(code, 1, "{stdout}\n{err}");
    assert!(err.contains("does not count"), "{err}");
    assert!(out.join("race_dp_strategy.toml").exists());
}

// ---- An attack's own caps and sections in the strategy file ----

use evlap::io::strategy_file::{load_strategy, strategy_toml};

/// A strategy file as this format was before attacks had their own caps and sections.
const OLD_STRATEGY: &str = r#"schema_version = 1
note = "written before attacks[].battery_current_a"

[shift]
up_rpm = [3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0]
down_rpm = [1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]

[[shift.sections]]
start_m = 100.0
end_m = 300.0
up_rpm = 3600.0
down_rpm = 1500.0
max_gear = 2

[target]
distance_m = [0.0, 300.0, 600.0]
speed_mps = [12.0, 10.0, 12.0]

[current_cap]
distance_m = [0.0, 600.0]
battery_current_a = [5.0, 4.0]

[[attacks]]
speed_scale = 1.0
cap_scale = 1.0

[[attacks]]
speed_scale = 0.95
cap_scale = 0.9
speed_mps = [11.0, 9.0, 11.0]
"#;

#[test]
fn old_strategy_files_load_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::write(dir.path(), "old.toml", OLD_STRATEGY);
    let s = load_strategy(&p, 8, 600.0, 2).unwrap();
    assert!(
        s.attacks
            .iter()
            .all(|a| a.cap_a.is_none() && a.sections.is_none())
    );
    assert_eq!(s.attack_cap_a(1), vec![4.5, 3.6]);
    assert_eq!(
        s.attack_target_mps(1),
        vec![11.0 * 0.95, 9.0 * 0.95, 11.0 * 0.95]
    );
    assert_eq!(s.attack_shift(1), s.shift);
    // Written back, it has no new key and reads back the same.
    let text = strategy_toml(&s, "again");
    assert_eq!(text.matches("[[shift.sections]]").count(), 1);
    assert!(!text.contains("attacks.sections"), "{text}");
    assert_eq!(text.matches("battery_current_a").count(), 1, "{text}");
    let q = common::write(dir.path(), "again.toml", &text);
    assert_eq!(load_strategy(&q, 8, 600.0, 2).unwrap(), s);
}

#[test]
fn an_attacks_own_caps_and_sections_round_trip_and_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let own = OLD_STRATEGY.to_string()
        + r#"battery_current_a = [7.0, 6.0]

[[attacks.sections]]
start_m = 400.0
end_m = 500.0
up_rpm = 1.0
down_rpm = 0.5
max_gear = 1
"#;
    let p = common::write(dir.path(), "own.toml", &own);
    let s = load_strategy(&p, 8, 600.0, 2).unwrap();
    // Attack 2's own caps (times its cap scale) and sections; attack 1 the shared ones.
    assert_eq!(s.attack_cap_a(0), vec![5.0, 4.0]);
    assert_eq!(s.attack_cap_a(1), vec![7.0 * 0.9, 6.0 * 0.9]);
    let sh = s.attack_shift(1);
    assert_eq!(sh.base, s.shift.base);
    assert_eq!(sh.sections.len(), 1);
    assert_eq!(
        (sh.sections[0].start_m, sh.sections[0].rule.max_gear),
        (400.0, 0)
    );
    assert_eq!(s.attack(1).shift, sh);
    assert_eq!(s.attack(0).shift, s.shift);
    let q = common::write(dir.path(), "again.toml", &strategy_toml(&s, ""));
    assert_eq!(load_strategy(&q, 8, 600.0, 2).unwrap(), s);

    // Range-checked with the field's path, one value per cap knot, and a cap profile needed.
    for (from, to, field) in [
        (
            "battery_current_a = [7.0, 6.0]",
            "battery_current_a = [7.0, -1.0]",
            "attacks[1].battery_current_a[1]",
        ),
        (
            "battery_current_a = [7.0, 6.0]",
            "battery_current_a = [7.0]",
            "attacks[1].battery_current_a",
        ),
        (
            "[current_cap]\ndistance_m = [0.0, 600.0]\nbattery_current_a = [5.0, 4.0]\n",
            "",
            "attacks[1].battery_current_a",
        ),
        (
            "start_m = 400.0",
            "start_m = -4.0",
            "attacks[1].sections[0].start_m",
        ),
        (
            "max_gear = 1\n",
            "max_gear = 9\n",
            "attacks[1].sections[0].max_gear",
        ),
    ] {
        assert!(own.contains(from), "{from}");
        let bad = own.replace(from, to);
        let p = common::write(dir.path(), "bad.toml", &bad);
        let e = load_strategy(&p, 8, 600.0, 2).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}

#[test]
fn a_seed_the_space_cannot_hold_is_raced_as_it_is_and_kept_when_it_wins() {
    // The race DP's strategy of the small race (its best prices, each attack its own caps and
    // gear sections) as an extra seed of a short search in the default space (4 target and 4
    // cap knots shared by the attacks): the projection loses it, its own race does not.
    let (car, track, race, settings) = small_race();
    let sc = common::shipped("kv40-race.toml");
    let kernel = evlap::sim::Kernel::new(&car, &track, sc.sim);
    let dp = RaceDp {
        car: &car,
        track: &track,
        kernel: &kernel,
        race: &race,
        base: &sc.strategy.shift,
        settings: &settings,
    };
    let trial = dp
        .trial(RacePrices {
            charge_s_per_ah: 400.0,
            heat_s_per_k2s: 0.05,
            tilt: 0.3,
        })
        .unwrap();
    assert!(trial.outcome.feasible(), "{:?}", trial.outcome.violation);
    let space = evlap::opt::strategy::default_space(
        &car,
        track.length_m,
        race.attacks,
        4,
        4,
        evlap::opt::strategy::ShiftSpace::Fixed(sc.strategy.shift.clone()),
    );
    let progress = evlap::opt::objective::Silent;
    let problem =
        evlap::opt::objective::RaceProblem::new(&car, &track, kernel, race, space, &progress);
    let found = evlap::opt::pipeline::optimise_seeded(
        &problem,
        &sc.strategy.shift,
        &evlap::opt::search::SearchSettings::evaluations(1, 96),
        evlap::opt::pipeline::Start {
            search_anyway: true,
            bound: None,
        },
        std::slice::from_ref(&trial.strategy),
        &evlap::opt::evaluator::InProcess,
    )
    .unwrap();
    let evlap::opt::pipeline::Optimisation::Optimised(o) = found else {
        panic!("the search ran")
    };
    let seed_s = trial.outcome.total_time_s;
    let searched_s = o.log.best.as_ref().unwrap().cost;
    eprintln!(
        "seed raced {seed_s:.2} s, the search's best {searched_s:.2} s, result {:.2} s ({:?})",
        o.outcome.total_time_s, o.incumbent_seed
    );
    // The result is the better of the two, and it is the seed exactly when the seed won.
    assert!(o.outcome.feasible());
    assert_eq!(
        o.outcome.total_time_s,
        seed_s.min(searched_s),
        "the better of the seed's own race and the search's"
    );
    assert_eq!(o.incumbent_seed.is_some(), seed_s < searched_s);
    if o.incumbent_seed.is_some() {
        assert_eq!(o.strategy, trial.strategy);
    }
}
