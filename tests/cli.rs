//! The command line: outputs of `simulate` and `check`, and every bad-input case giving a
//! one-line error that names the file and the field (or row), with exit code 2.

mod common;

use common::evlap;

use std::path::Path;

/// Runs `simulate` on a scenario text and expects a bad-input error mentioning every needle.
fn expect_bad_scenario(text: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let path = common::write(dir.path(), "bad.toml", text);
    expect_bad(
        &[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            dir.path().join("out").to_str().unwrap(),
        ],
        needles,
    );
    assert!(!dir.path().join("out").exists(), "no output on bad input");
}

fn expect_bad(args: &[&str], needles: &[&str]) {
    let (code, _out, err) = evlap(args);
    assert_eq!(code, 2, "exit code for {args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err:?}");
    }
}

fn kv40() -> String {
    common::shipped_text_absolute("kv40-race.toml")
}

#[test]
fn simulate_writes_trace_summary_and_scenario_copy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (code, stdout, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--target-speed-kmh",
        "45",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("status finished"), "{stdout}");
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    for col in [
        "time_s",
        "distance_m",
        "speed_mps",
        "accel_mps2",
        "elevation_m",
        "grade",
        "gear",
        "motor_speed_rpm",
        "motor_torque_nm",
        "motor_current_a",
        "battery_current_a",
        "battery_voltage_v",
        "soc",
        "breaker_heat",
    ] {
        assert!(header.contains(&col), "missing column {col}");
    }
    let rows = trace.lines().count() - 1;
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "status",
        "lap_time_s",
        "distance_m",
        "energy_wh",
        "charge_ah",
        "soc_end",
        "max_battery_current_a",
        "shifts",
    ] {
        assert!(summary.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(summary["status"], "finished");
    // The summary agrees with the trace: last row at the lap time and the lap distance.
    let last: Vec<f64> = trace
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let lap = summary["lap_time_s"].as_f64().unwrap();
    assert_eq!(last[0], lap);
    assert!((last[1] - summary["distance_m"].as_f64().unwrap()).abs() < 1e-9);
    assert!(rows as f64 > lap / 0.05);
    assert_eq!(
        std::fs::read_to_string(out.join("scenario.toml")).unwrap(),
        std::fs::read_to_string(common::root().join("scenarios/kv40-race.toml")).unwrap()
    );
}

#[test]
fn check_prints_the_gear_design_checks() {
    let (code, stdout, err) = evlap(&["check", "scenarios/ene1-suzuka.toml"]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("valid"));
    assert!(stdout.contains("G_min"), "{stdout}");
    assert!(stdout.contains("G_max"), "{stdout}");
    // gear 1 of the Alfine with 22/90: 90/22/0.527 = 7.76
    assert!(stdout.contains("7.76"), "{stdout}");
}

#[test]
fn unknown_key_is_named() {
    let t = kv40().replace("[vehicle]\n", "[vehicle]\nmass_lb = 3\n");
    expect_bad_scenario(&t, &["bad.toml", "vehicle", "mass_lb"]);
}

#[test]
fn missing_field_is_named() {
    let t = kv40().replace("mass_kg = 85.0\n", "");
    expect_bad_scenario(&t, &["bad.toml", "vehicle", "mass_kg"]);
}

#[test]
fn non_positive_mass_and_radius() {
    expect_bad_scenario(
        &kv40().replace("mass_kg = 85.0", "mass_kg = 0.0"),
        &["bad.toml", "vehicle.mass_kg", "> 0"],
    );
    expect_bad_scenario(
        &kv40().replace("mass_kg = 85.0", "mass_kg = -5"),
        &["vehicle.mass_kg"],
    );
    expect_bad_scenario(
        &kv40().replace("wheel_radius_m = 0.17", "wheel_radius_m = -0.17"),
        &["bad.toml", "vehicle.wheel_radius_m"],
    );
}

#[test]
fn wrong_type_is_named_with_its_line() {
    let t = kv40().replace("mass_kg = 85.0", "mass_kg = \"heavy\"");
    expect_bad_scenario(&t, &["bad.toml", "line", "vehicle.mass_kg"]);
}

#[test]
fn controller_limiters_out_of_range() {
    expect_bad_scenario(
        &kv40().replace("undervoltage_limit_v = 40.2", "undervoltage_limit_v = 39.0"),
        &[
            "bad.toml",
            "controller.undervoltage_limit_v",
            "cutoff_voltage_v",
            "39",
        ],
    );
    expect_bad_scenario(
        &kv40().replace("breaker_heat_limit = 0.895", "breaker_heat_limit = 1.2"),
        &["bad.toml", "controller.breaker_heat_limit", "(0, 1]"],
    );
}

#[test]
fn initial_soc_outside_unit_interval() {
    expect_bad_scenario(
        &kv40().replace("initial_soc = 1.0", "initial_soc = 1.5"),
        &["battery.initial_soc", "[0, 1]"],
    );
}

#[test]
fn per_gear_lists_must_match_the_gears() {
    let t = kv40().replace(
        "hub_efficiencies = [0.88, 0.89, 0.90, 0.90, 0.95, 0.90, 0.89, 0.88]",
        "hub_efficiencies = [0.9]",
    );
    expect_bad_scenario(&t, &["drivetrain.hub_efficiencies", "one value per gear"]);
    let t = kv40().replace("1.223, 1.419", "1.423, 1.419");
    expect_bad_scenario(&t, &["drivetrain.hub_ratios[6]"]);
}

/// Copies the shipped data to a temp dir, lets `edit` change one file, and points a scenario at it.
fn with_edited_data(
    file: &str,
    edit: impl Fn(String) -> String,
) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    for e in std::fs::read_dir(common::root().join("scenarios/data")).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), data.join(e.file_name())).unwrap();
        }
    }
    let p = data.join(file);
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, edit(text)).unwrap();
    let scen = common::write(
        dir.path(),
        "s.toml",
        &std::fs::read_to_string(common::root().join("scenarios/kv40-race.toml")).unwrap(),
    );
    (dir, scen)
}

fn simulate_args(scen: &Path) -> Vec<String> {
    vec![
        "simulate".into(),
        scen.to_str().unwrap().into(),
        "--out".into(),
        scen.with_extension("out").to_str().unwrap().into(),
    ]
}

fn expect_bad_data(file: &str, edit: impl Fn(String) -> String, needles: &[&str]) {
    let (_dir, scen) = with_edited_data(file, edit);
    let args = simulate_args(&scen);
    let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    expect_bad(&args, needles);
}

#[test]
fn cell_table_not_monotonic_names_the_row() {
    // Swap SOC 0.45 for 0.40 in the row of 0.45: not increasing.
    expect_bad_data(
        "nimh_aa_cell_representative.csv",
        |t| t.replace("0.45,1.278", "0.40,1.278"),
        &[
            "nimh_aa_cell_representative.csv",
            "row",
            "column soc",
            "strictly increasing",
        ],
    );
}

#[test]
fn cell_table_soc_outside_unit_interval() {
    expect_bad_data(
        "nimh_aa_cell_representative.csv",
        |t| t.replace("1.00,1.410", "1.05,1.410"),
        &[
            "nimh_aa_cell_representative.csv",
            "column soc",
            "outside [0, 1]",
        ],
    );
}

#[test]
fn motor_map_not_monotonic_in_speed() {
    expect_bad_data(
        "motor_map_maxon_re65_48v.csv",
        |t| t.replace(",300,400,", ",300,300,"),
        &[
            "motor_map_maxon_re65_48v.csv",
            "speed_rpm",
            "strictly increasing",
        ],
    );
}

#[test]
fn malformed_csv_names_the_row() {
    expect_bad_data(
        "nimh_aa_cell_representative.csv",
        |t| t.replace("0.50,1.283,0.0336", "0.50,1.283"),
        &["nimh_aa_cell_representative.csv", "row"],
    );
    expect_bad_data(
        "nimh_aa_cell_representative.csv",
        |t| t.replace("0.50,1.283,0.0336", "0.50,one,0.0336"),
        &[
            "nimh_aa_cell_representative.csv",
            "column ocv_v",
            "not a number",
        ],
    );
}

#[test]
fn unreadable_csv_names_the_file() {
    let t = kv40().replace("nimh_aa_cell_representative.csv", "no_such_cells.csv");
    expect_bad_scenario(&t, &["no_such_cells.csv", "cannot read"]);
}

#[test]
fn target_table_must_cover_the_lap() {
    let dir = tempfile::tempdir().unwrap();
    let table = common::write(
        dir.path(),
        "t.csv",
        "distance_m,target_speed_kmh\n0,40\n3000,50\n",
    );
    let out = dir.path().join("o");
    expect_bad(
        &[
            "simulate",
            "scenarios/kv40-race.toml",
            "--target-table",
            table.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["t.csv", "distance_m", "whole lap"],
    );
    let table = common::write(
        dir.path(),
        "t2.csv",
        "distance_m,target_speed_kmh\n0,40\n3000,50\n2000,50\n6000,40\n",
    );
    expect_bad(
        &[
            "simulate",
            "scenarios/kv40-race.toml",
            "--target-table",
            table.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["t2.csv", "row 4", "distance_m"],
    );
    // a good table runs
    let table = common::write(
        dir.path(),
        "t3.csv",
        "distance_m,target_speed_kmh\n0,40\n3000,50\n5803,40\n",
    );
    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--target-table",
        table.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn missing_scenario_file() {
    expect_bad(
        &["check", "scenarios/nope.toml"],
        &["nope.toml", "cannot read"],
    );
}

#[test]
fn shipped_motor_map_is_the_documented_dc_model() {
    // `evlap motor-map` with its defaults regenerates the shipped file byte for byte ...
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map.csv");
    let (code, _, err) = evlap(&["motor-map", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let shipped = common::root().join("scenarios/data/motor_map_maxon_re65_48v.csv");
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        std::fs::read_to_string(&shipped).unwrap()
    );
    // ... and the table read from it is exact at its nodes: T = K_t (I − I₀) at every (I, n).
    let map = evlap::io::tables::read_motor_map(&shipped).unwrap();
    let m = evlap::model::motor::DcMotor::MAXON_RE65_48V;
    for (ix, &i) in map.x_axis().points().iter().enumerate() {
        for (iy, &n) in map.y_axis().points().iter().enumerate() {
            let want = m.torque_nm(i, n * evlap::model::motor::RPM_TO_RAD_PER_S);
            assert!((map.eval(i, n) - want).abs() < 5e-7, "({i} A, {n} rpm)");
            assert_eq!(map.eval(i, n), map.node(ix, iy));
        }
    }
}
