//! Calibration against synthetic logs that evlap writes itself: a kv40 car with known,
//! non-default C_d·A, C_rr and pack is simulated over three laps (40, 50 and 58 km/h targets,
//! one continuous run), resampled to 10 Hz and spoiled like a real logger (speed noise and
//! 0.1 km/h steps, a 0.05 A current-sensor offset, current and voltage noise and steps, a GPS
//! error of 3 m correlated over 5 s). The fit starts from the scenario's values.

mod common;

use std::path::Path;

use evlap::io::Scenario;
use evlap::io::log::Log;
use evlap::io::tables::read_profile;
use evlap::model::table::Table1;
use evlap::opt::calibrate::fit::{FitSet, calibrate};
use evlap::opt::calibrate::position::{Centreline, GpsFrame, Road, positions, sin_grades};
use evlap::opt::calibrate::{Param, Prepared, Subject, prepare};
use evlap::sim::{LapStart, run_lap};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The true car of the synthetic logs.
#[derive(Debug, Clone, Copy)]
struct Truth {
    cda_m2: f64,
    crr: f64,
    cell_capacity_ah: f64,
    cell_resistance_factor: f64,
}

const TRUTH: Truth = Truth {
    cda_m2: 0.050,
    crr: 0.0040,
    cell_capacity_ah: 1.85,
    cell_resistance_factor: 1.15,
};

/// Suzuka's track frame: the TUMFTM origin at the zaggyai start/finish point, x/y turned 0.9°
/// from east/north (see docs/calibration.md).
const SUZUKA: GpsFrame = GpsFrame {
    lat0_deg: 34.845_031_2,
    lon0_deg: 136.538_644_9,
    rotation_deg: -0.9,
};

/// The noise-free log (every column) and the true lap times and battery energy.
struct Synthetic {
    t: Vec<f64>,
    v: Vec<f64>,
    d: Vec<f64>,
    ib: Vec<f64>,
    vb: Vec<f64>,
    im: Vec<f64>,
    gear: Vec<f64>,
    lap_times_s: Vec<f64>,
    energy_wh: f64,
}

fn kv40() -> Scenario {
    common::shipped("kv40-race.toml")
}

fn centreline(sc: &Scenario) -> Centreline {
    let dir = sc.path.parent().unwrap();
    let p = read_profile(&dir.join(&sc.file.track.profile_csv), "z_smooth_m").unwrap();
    Centreline {
        s_m: p.distance_m,
        x_m: p.x_m,
        y_m: p.y_m,
        length_m: sc.track.length_m,
    }
}

/// Three continuous laps of the true car, resampled to `hz`.
fn simulate(sc: &Scenario, truth: Truth, hz: f64) -> Synthetic {
    let mut car = sc.car.clone();
    let r = &car.battery.cell_resistance_ohm;
    car.battery.cell_resistance_ohm = Table1::new(
        "soc",
        r.axis().points().to_vec(),
        r.values()
            .iter()
            .map(|x| x * truth.cell_resistance_factor)
            .collect(),
    )
    .unwrap();
    let mut params = car.params;
    params.drag_area_m2 = truth.cda_m2;
    params.rolling_resistance = truth.crr;
    params.cell_capacity_ah = truth.cell_capacity_ah;
    let kernel = sc.kernel();
    let mut start = sc.start;
    let (mut t0, mut d0) = (0.0, 0.0);
    let mut rows: Vec<[f64; 7]> = Vec::new();
    let mut lap_times_s = Vec::new();
    let mut energy_wh = 0.0;
    for (lap, kmh) in [40.0, 50.0, 58.0].into_iter().enumerate() {
        let run = run_lap(
            &car,
            &sc.track,
            &kernel,
            &params,
            &sc.strategy_at_kmh(kmh),
            &start,
        );
        assert!(
            run.summary.finished(),
            "lap {lap}: {:?}",
            run.summary.status
        );
        let tr = &run.trace;
        for i in usize::from(lap > 0)..tr.len() {
            rows.push([
                t0 + tr.time_s[i],
                tr.speed_mps[i],
                d0 + tr.distance_m[i],
                tr.battery_current_a[i],
                tr.battery_voltage_v[i],
                tr.motor_current_a[i],
                tr.gear[i] as f64,
            ]);
        }
        lap_times_s.push(run.summary.lap_time_s);
        energy_wh += run.summary.energy_wh;
        t0 += run.summary.lap_time_s;
        d0 += sc.track.length_m;
        start = LapStart {
            soc: run.end.soc,
            breaker: run.end.breaker,
            speed_mps: run.end.speed_mps,
        };
    }
    // A logger goes on recording past the line: ten more seconds at the last lap's pace, so that
    // the last lap's end lies inside the log (not counted in the laps or their energy).
    let tail = run_lap(
        &car,
        &sc.track,
        &kernel,
        &params,
        &sc.strategy_at_kmh(58.0),
        &start,
    );
    let tr = &tail.trace;
    for i in 1..tr.len() {
        if tr.time_s[i] > 10.0 {
            break;
        }
        rows.push([
            t0 + tr.time_s[i],
            tr.speed_mps[i],
            d0 + tr.distance_m[i],
            tr.battery_current_a[i],
            tr.battery_voltage_v[i],
            tr.motor_current_a[i],
            tr.gear[i] as f64,
        ]);
    }
    // Resample: speed, distance, voltage interpolated; the currents and gear of the step the
    // sample falls in (the simulator holds them over a step).
    let mut s = Synthetic {
        t: vec![],
        v: vec![],
        d: vec![],
        ib: vec![],
        vb: vec![],
        im: vec![],
        gear: vec![],
        lap_times_s,
        energy_wh,
    };
    let end = rows.last().unwrap()[0];
    let mut j = 0;
    let mut k = 0;
    loop {
        let t = k as f64 / hz;
        if t > end {
            break;
        }
        while j + 2 < rows.len() && rows[j + 1][0] <= t {
            j += 1;
        }
        let (a, b) = (rows[j], rows[j + 1]);
        let f = ((t - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0);
        let lerp = |c: usize| a[c] + f * (b[c] - a[c]);
        s.t.push(t);
        s.v.push(lerp(1));
        s.d.push(lerp(2));
        s.ib.push(a[3]);
        s.vb.push(a[4]);
        s.im.push(a[5]);
        s.gear.push(a[6]);
        k += 1;
    }
    s
}

fn quantise(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

/// The logger's view of a synthetic run, spoiled with noise of seed `seed`.
fn spoil(sc: &Scenario, line: &Centreline, s: &Synthetic, seed: u64, path: &Path) -> Log {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut n = |sd: f64| sd * unit.sample(&mut rng);
    let dt = s.t[1] - s.t[0];
    let rho = (-dt / 5.0_f64).exp();
    let (mut ex, mut ey) = (n(3.0), n(3.0));
    let mut log = Log {
        path: path.to_path_buf(),
        lat_deg: Some(vec![]),
        lon_deg: Some(vec![]),
        battery_voltage_v: Some(vec![]),
        motor_current_a: Some(vec![]),
        gear: Some(s.gear.clone()),
        ..Log::default()
    };
    for i in 0..s.t.len() {
        log.time_s.push(s.t[i]);
        log.speed_mps
            .push(quantise((s.v[i] + n(SPEED_NOISE_MPS)).max(0.0) * 3.6, 0.1) / 3.6);
        log.battery_current_a
            .push(quantise(s.ib[i] + 0.05 + n(0.02), 0.01));
        log.motor_current_a
            .as_mut()
            .unwrap()
            .push(quantise(s.im[i] + n(0.05), 0.01));
        log.battery_voltage_v
            .as_mut()
            .unwrap()
            .push(quantise(s.vb[i] + n(0.02), 0.01));
        let sd = 3.0 * (1.0 - rho * rho).sqrt();
        ex = rho * ex + n(sd);
        ey = rho * ey + n(sd);
        let (x, y) = line.point(s.d[i]);
        let (lat, lon) = SUZUKA.to_lat_lon(x + ex, y + ey);
        log.lat_deg.as_mut().unwrap().push(lat);
        log.lon_deg.as_mut().unwrap().push(lon);
        log.lines.push(i as u64 + 2);
    }
    let _ = sc;
    log
}

/// The scenario as the calibration sees it.
fn subject(sc: &Scenario) -> Subject<'_> {
    Subject {
        car: &sc.car,
        track: &sc.track,
        shift: &sc.strategy.shift,
        initial_soc: sc.start.soc,
    }
}

fn prepared(sc: &Scenario, line: &Centreline, log: Log) -> Prepared {
    let pos = positions(&log, Road::Track, &sc.track, Some(line), Some(&SUZUKA)).unwrap();
    let sin = sin_grades(Road::Track, &sc.track, &pos);
    prepare(&subject(sc), log, pos, sin)
}

const WINDOW_S: f64 = 20.0;

/// Speed noise of the synthetic logger, m/s (σ; on top of 0.1 km/h steps).
const SPEED_NOISE_MPS: f64 = 0.05;

const DEFAULT_FIT: FitSet = FitSet {
    cda: true,
    crr: true,
    mass: false,
    drivetrain: false,
    battery: true,
};

fn truth_of(p: Param) -> f64 {
    match p {
        Param::Cda => TRUTH.cda_m2,
        Param::Crr => TRUTH.crr,
        Param::Capacity => TRUTH.cell_capacity_ah,
        Param::Resistance => TRUTH.cell_resistance_factor,
        _ => unreachable!(),
    }
}

#[test]
fn recovers_the_true_car_and_sigma_covers_the_error() {
    let sc = kv40();
    let line = centreline(&sc);
    let syn = simulate(&sc, TRUTH, 10.0);
    let seeds = 24;
    let mut within = [0usize; 4];
    let mut worst = [0.0f64; 4];
    let mut cda_within_5 = 0;
    for seed in 0..seeds {
        let log = spoil(&sc, &line, &syn, seed, Path::new("synthetic.csv"));
        let cal = calibrate(
            &subject(&sc),
            &[prepared(&sc, &line, log)],
            DEFAULT_FIT,
            WINDOW_S,
        )
        .unwrap();
        for (k, (p, e)) in cal.fitted.iter().enumerate() {
            let err = e.value - truth_of(*p);
            if seed == 0 {
                eprintln!(
                    "{}: {:.5} ± {:.5} (true {:.5}, error {:+.2} %)",
                    p.name(),
                    e.value,
                    e.sigma,
                    truth_of(*p),
                    100.0 * err / truth_of(*p)
                );
            }
            let rel = (err / truth_of(*p)).abs();
            worst[k] = worst[k].max(rel);
            if err.abs() <= e.sigma {
                within[k] += 1;
            }
            match p {
                Param::Cda => {
                    assert!(rel < 0.07, "seed {seed}: C_d·A {e:?}");
                    cda_within_5 += usize::from(rel < 0.05);
                }
                Param::Crr => assert!(rel < 0.10, "seed {seed}: C_rr {e:?}"),
                _ => assert!(rel < 0.01, "seed {seed}: {} {e:?}", p.name()),
            }
        }
        if seed == 0 {
            eprintln!("warnings: {:?}", cal.warnings);
        }
    }
    eprintln!(
        "within 1 σ over {seeds} seeds: {within:?}; worst relative errors {worst:?}; C_d·A within 5 % on {cda_within_5}"
    );
    // C_d·A within 5 % on at least 90 % of the seeds; σ covers C_d·A's and C_rr's errors at
    // about the stated rate (68 % for 1 σ; 24 seeds put 45–90 % inside two binomial σ).
    assert!(
        cda_within_5 * 10 >= seeds as usize * 9,
        "{cda_within_5} of {seeds}"
    );
    for (k, w) in within.iter().take(2).enumerate() {
        let rate = *w as f64 / seeds as f64;
        assert!(
            (0.45..=0.9).contains(&rate),
            "parameter {k}: 1 σ covers {rate}"
        );
    }
}

/// Writes a log as a hobby logger would: its own headers with units in brackets, current in mA.
fn write_logger_csv(log: &Log, path: &Path) {
    let mut s = String::from(
        "Time (s),Speed (km/h),Pack current (mA),Pack voltage (V),Motor current (A),Gear,Latitude (deg),Longitude (deg),Temp (C)\n",
    );
    for i in 0..log.len() {
        s.push_str(&format!(
            "{:.2},{:.1},{:.0},{:.2},{:.2},{},{:.8},{:.8},25\n",
            log.time_s[i],
            log.speed_mps[i] * 3.6,
            log.battery_current_a[i] * 1000.0,
            log.battery_voltage_v.as_ref().unwrap()[i],
            log.motor_current_a.as_ref().unwrap()[i],
            log.gear.as_ref().unwrap()[i],
            log.lat_deg.as_ref().unwrap()[i],
            log.lon_deg.as_ref().unwrap()[i],
        ));
    }
    std::fs::write(path, s).unwrap();
}

const LOGGER_MAP: &str = r#"
[columns]
time_s = { column = "Time (s)" }
speed_kmh = { column = "Speed (km/h)" }
battery_current_a = { column = "Pack current (mA)" }
battery_voltage_v = { column = "Pack voltage (V)" }
motor_current_a = { column = "Motor current (A)" }
gear = { column = "Gear" }
lat_deg = { column = "Latitude (deg)" }
lon_deg = { column = "Longitude (deg)" }
"#;

/// `evlap calibrate` of kv40-race on the logger's CSV through its column map, on Suzuka's GPS
/// frame, into `out`.
fn calibrate_command(csv: &Path, map: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec![
        "calibrate",
        "scenarios/kv40-race.toml",
        csv.to_str().unwrap(),
        "--columns",
        map.to_str().unwrap(),
        "--gps-origin",
        "34.8450312,136.5386449,-0.9",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    common::evlap(&args)
}

#[test]
fn calibrate_command_writes_a_scenario_that_replays_the_log() {
    let sc = kv40();
    let line = centreline(&sc);
    let syn = simulate(&sc, TRUTH, 10.0);
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("testday.csv");
    write_logger_csv(&spoil(&sc, &line, &syn, 7, &csv), &csv);
    let map = dir.path().join("logger.toml");
    std::fs::write(&map, LOGGER_MAP).unwrap();
    if let Ok(keep) = std::env::var("CAL_KEEP") {
        std::fs::copy(&csv, Path::new(&keep).join("testday.csv")).unwrap();
        std::fs::copy(&map, Path::new(&keep).join("logger.toml")).unwrap();
    }
    let out = dir.path().join("cal");
    let (code, stdout, stderr) = calibrate_command(&csv, &map, &out, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    eprintln!("{stdout}{stderr}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap())
            .unwrap();
    let p = &j["parameters"];
    for (name, truth, tol) in [
        ("cda_m2", TRUTH.cda_m2, 0.07),
        ("crr", TRUTH.crr, 0.10),
        ("cell_capacity_ah", TRUTH.cell_capacity_ah, 0.01),
        ("cell_resistance_factor", TRUTH.cell_resistance_factor, 0.01),
    ] {
        let v = p[name]["value"].as_f64().unwrap();
        assert!(p[name]["sigma"].as_f64().unwrap() > 0.0);
        assert!((v / truth - 1.0).abs() < tol, "{name}: {v} against {truth}");
    }
    assert!(
        p.get("mass_kg").is_none(),
        "mass is not fitted unless asked"
    );
    // The replay: lap times within 1 %, energy within 2 % of the log's and of the truth.
    let log = &j["logs"][0];
    let laps: Vec<f64> = serde_json::from_value(log["lap_times_s"].clone()).unwrap();
    let replay: Vec<f64> = serde_json::from_value(log["replay_lap_times_s"].clone()).unwrap();
    assert_eq!(laps.len(), 3, "{log}");
    assert_eq!(replay.len(), 3, "{log}");
    for k in 0..3 {
        assert!(
            (laps[k] / syn.lap_times_s[k] - 1.0).abs() < 0.01,
            "{laps:?}"
        );
        assert!(
            (replay[k] / laps[k] - 1.0).abs() < 0.01,
            "{replay:?} {laps:?}"
        );
    }
    let (e_log, e_rep) = (
        log["energy_wh"].as_f64().unwrap(),
        log["replay_energy_wh"].as_f64().unwrap(),
    );
    assert!((e_rep / e_log - 1.0).abs() < 0.02, "{e_rep} {e_log}");
    assert!(
        (e_rep / syn.energy_wh - 1.0).abs() < 0.02,
        "{e_rep} {}",
        syn.energy_wh
    );
    // The calibrated scenario loads, carries its values and σ, and simulates.
    let cal = Scenario::load(&out.join("calibrated.toml")).unwrap();
    let cda = cal.car.params.drag_area_m2;
    assert!((cda - p["cda_m2"]["value"].as_f64().unwrap()).abs() < 1e-6);
    let text = std::fs::read_to_string(out.join("calibrated.toml")).unwrap();
    assert!(text.contains("CALIBRATED from testday.csv: σ"), "{text}");
    let (code, _, stderr) = common::evlap(&[
        "simulate",
        out.join("calibrated.toml").to_str().unwrap(),
        "--no-plots",
        "--out",
        dir.path().join("sim").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let svg = std::fs::read_to_string(out.join("residuals_testday.svg")).unwrap();
    assert!(svg.contains("replayed"));
    // Without --uncertainty the [uncertainty] table is the scenario's, line for line.
    let table = |t: &str| t[t.find("\n[uncertainty]").unwrap()..].to_string();
    let shipped = std::fs::read_to_string(common::root().join("scenarios/kv40-race.toml")).unwrap();
    assert_eq!(table(&text), table(&shipped));
    uncertainty_from_the_calibration(&csv, &map, dir.path(), p);
}

/// `--uncertainty`: the fitted parameters' spreads become normals with the calibration's σ
/// about the fitted values, truncated to the physical range; the others keep the scenario's;
/// `assess` runs on the result.
fn uncertainty_from_the_calibration(csv: &Path, map: &Path, dir: &Path, p: &serde_json::Value) {
    use evlap::model::uncertainty::{Dist, Param as U};
    let out = dir.join("cal_u");
    let (code, stdout, stderr) =
        calibrate_command(csv, map, &out, &["--uncertainty", "--no-plots"]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let cal = Scenario::load(&out.join("calibrated.toml")).unwrap();
    let (u, shipped) = (
        cal.uncertainty.as_ref().unwrap(),
        kv40().uncertainty.unwrap(),
    );
    let dist = |u: &evlap::model::uncertainty::Uncertainty, k: U| {
        u.dists
            .iter()
            .find(|(q, _)| *q == k)
            .map(|(_, d)| *d)
            .unwrap()
    };
    let value = |name: &str| p[name]["value"].as_f64().unwrap();
    let sigma = |name: &str| p[name]["sigma"].as_f64().unwrap();
    for (k, name, mean, sd) in [
        (U::DragAreaM2, "cda_m2", value("cda_m2"), sigma("cda_m2")),
        (U::RollingResistance, "crr", value("crr"), sigma("crr")),
        (
            U::CellCapacityScale,
            "cell_capacity_ah",
            1.0,
            sigma("cell_capacity_ah") / value("cell_capacity_ah"),
        ),
        (
            U::CellResistanceScale,
            "cell_resistance_factor",
            1.0,
            sigma("cell_resistance_factor") / value("cell_resistance_factor"),
        ),
    ] {
        let (lo, hi) = k.physical_range();
        match dist(u, k) {
            Dist::Normal {
                mean: m,
                sd: s,
                lo: l,
                hi: h,
            } => {
                assert!(
                    (m / mean - 1.0).abs() < 1e-4,
                    "{name}: mean {m} against {mean}"
                );
                assert!((s / sd - 1.0).abs() < 2e-3, "{name}: σ {s} against {sd}");
                assert_eq!((l, h), (lo, hi), "{name}");
                let Dist::Normal { sd: old, .. } = dist(&shipped, k) else {
                    panic!("kv40 ships a normal for {name}");
                };
                assert!(
                    s < 0.5 * old,
                    "{name}: σ {s} is not narrower than the shipped {old}"
                );
            }
            d => panic!("{name}: {d:?}"),
        }
    }
    for k in [
        U::BreakerTripMultiple,
        U::MassKg,
        U::AmbientC,
        U::DriverDelayS,
    ] {
        assert_eq!(
            dist(u, k),
            dist(&shipped, k),
            "{k:?} keeps the scenario's spread"
        );
    }
    let text = std::fs::read_to_string(out.join("calibrated.toml")).unwrap();
    assert!(
        text.contains("drag_area_m2 = { dist = \"normal\", sd = "),
        "{text}"
    );
    assert!(
        text.contains("CALIBRATED from testday.csv: cda_m2 σ"),
        "{text}"
    );
    // assess runs on it (a constant 50 km/h plan, a few cars).
    let lap = cal.track.length_m;
    let plan = evlap::sim::RaceStrategy {
        shift: cal.strategy.shift.clone(),
        target: evlap::sim::KnotProfile {
            distance_m: vec![0.0, lap],
            values: vec![50.0 / 3.6; 2],
        },
        current_cap: None,
        attacks: vec![Default::default(); cal.race.attacks],
    };
    let plan_path = dir.join("plan.toml");
    std::fs::write(
        &plan_path,
        evlap::io::strategy_file::strategy_toml(&plan, "constant 50 km/h"),
    )
    .unwrap();
    let (code, stdout, stderr) = common::evlap(&[
        "assess",
        out.join("calibrated.toml").to_str().unwrap(),
        "--strategy",
        plan_path.to_str().unwrap(),
        "--samples",
        "8",
        "--json",
        "--no-plots",
        "--out",
        dir.join("assess").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(j["samples"], 8, "{j}");
}

/// A coast-down log on a straight road of 0.2 % grade with a 1 m/s wind along it: six runs from
/// 15 m/s to 3 m/s, alternating direction, 10 Hz, speed noise 0.05 m/s; the drive (3 A) brings
/// the car back up between runs.
fn coastdown_csv(path: &Path, (a, b, c): (f64, f64, f64), mass_kg: f64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let noise = Normal::new(0.0, 0.05).unwrap();
    let (g, sin, wind) = (9.81, 0.002, 1.0);
    let mut s = String::from("time_s,speed_mps,battery_current_a\n");
    let mut t = 0.0;
    for run in 0..6 {
        let dir = if run % 2 == 0 { 1.0 } else { -1.0 };
        // Back up to speed with the drive on.
        for k in 0..100 {
            let v = 3.0 + 12.0 * k as f64 / 100.0;
            s.push_str(&format!("{t:.2},{v:.3},3.0\n"));
            t += 0.1;
        }
        let mut v: f64 = 15.0;
        while v > 3.0 {
            s.push_str(&format!("{t:.2},{:.3},0.0\n", v + noise.sample(&mut rng)));
            for _ in 0..10 {
                let rel = v - dir * wind;
                let f = a + b * v + c * rel * rel.abs() + mass_kg * g * dir * sin;
                v -= f / mass_kg * 0.01;
            }
            t += 0.1;
        }
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn coastdown_recovers_a_known_road_load() {
    let (a, b, c, m) = (2.92, 0.05, 0.0273, 85.0);
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("coast.csv");
    coastdown_csv(&csv, (a, b, c), m);
    let out = dir.path().join("out");
    let (code, stdout, stderr) = common::evlap(&[
        "coastdown",
        csv.to_str().unwrap(),
        "--mass-kg",
        "85",
        "--air-density-kgpm3",
        "1.2",
        "--road",
        "flat:0.2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    eprintln!("{stdout}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap())
            .unwrap();
    let r = &j["road_load"];
    let got = |k: &str| {
        (
            r[k]["value"].as_f64().unwrap(),
            r[k]["sigma"].as_f64().unwrap(),
        )
    };
    // The wind adds C w² to A when the directions are averaged and cancels in B. Speed noise
    // makes A, B and C strongly correlated: each within 3 σ of the truth.
    for (k, truth) in [("a_n", a + c), ("b_n_per_mps", b), ("c_n_per_mps2", c)] {
        let (v, sd) = got(k);
        assert!(
            (v - truth).abs() < 3.0 * sd,
            "{k}: {v} ± {sd} against {truth}"
        );
    }
    // Each direction alone sees B ∓ 2 C w: the difference is 4 C w.
    let d = &j["directions"];
    let bd = |i: usize| {
        let f = &d[i]["fit"]["b_n_per_mps"];
        (f["value"].as_f64().unwrap(), f["sigma"].as_f64().unwrap())
    };
    let ((bp, sp), (bm, sm)) = (bd(0), bd(1));
    assert!(
        (bm - bp - 4.0 * c).abs() < 3.0 * (sp * sp + sm * sm).sqrt(),
        "{d}"
    );
    let p = &j["parameters"];
    let ci = &j["confidence_95"]["crr"];
    let truth = a / (m * 9.81);
    assert!(
        ci[0].as_f64().unwrap() < truth && truth < ci[1].as_f64().unwrap(),
        "{p} {ci}"
    );
    let ci = &j["confidence_95"]["cda_m2"];
    let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
    assert!(lo < 2.0 * c / 1.2 && 2.0 * c / 1.2 < hi, "{ci}");
}

#[test]
fn bad_logs_exit_2_naming_file_row_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &str)] = &[
        (
            "empty.csv",
            "time_s,speed_mps,battery_current_a\n",
            "the log is empty",
        ),
        (
            "missing.csv",
            "time_s,speed_mps\n0,1\n0.1,1\n",
            "header: missing column battery_current_a",
        ),
        (
            "backwards.csv",
            "time_s,speed_mps,battery_current_a\n0,1,1\n0.1,1,1\n0.1,1,1\n",
            "row 4, column time_s: time 0.1 s does not increase",
        ),
        (
            "gap.csv",
            "time_s,speed_mps,battery_current_a\n0,1,1\n0.1,1,1\n0.2,1,1\n5.2,1,1\n",
            "row 5, column time_s: a gap of 5.000 s",
        ),
        (
            "nan.csv",
            "time_s,speed_mps,battery_current_a\n0,1,1\n0.1,NaN,1\n",
            "row 3, column speed_mps: \"NaN\" is not a finite number",
        ),
        (
            "units.csv",
            "Time (fortnights),speed_mps,battery_current_a\n0,1,1\n0.1,1,1\n",
            "column Time (fortnights): unknown unit \"fortnights\" for time_s",
        ),
    ];
    let map = dir.path().join("map.toml");
    std::fs::write(
        &map,
        "[columns]\ntime_s = { column = \"Time (fortnights)\" }\n",
    )
    .unwrap();
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let mut args = vec![
            "calibrate",
            "scenarios/kv40-race.toml",
            path.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
        ];
        if *name == "units.csv" {
            args.extend(["--columns", map.to_str().unwrap()]);
        }
        let (code, _, stderr) = common::evlap(&args);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(
            stderr.contains(name) && stderr.contains(want),
            "{name}: {stderr}"
        );
    }
    // A log too short to identify anything.
    let path = dir.path().join("short.csv");
    let mut s = String::from("time_s,speed_mps,battery_current_a\n");
    for i in 0..50 {
        s.push_str(&format!(
            "{},{},2.0\n",
            i as f64 * 0.1,
            5.0 + 0.01 * i as f64
        ));
    }
    std::fs::write(&path, s).unwrap();
    let (code, _, stderr) = common::evlap(&[
        "calibrate",
        "scenarios/kv40-race.toml",
        path.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("short.csv") && stderr.contains("too short to calibrate"),
        "{stderr}"
    );
}
