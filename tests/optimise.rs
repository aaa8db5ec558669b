//! The optimiser end to end: deterministic for a seed, a killed run resumes to the same result,
//! `evlap race` reproduces its summary, it beats the paper's baseline, and the paper's car is
//! reported infeasible for the race.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn evlap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_evlap"));
    c.current_dir(common::root());
    c
}

/// A small, quick search: few knots, a small swarm.
const SMALL: [&str; 8] = [
    "--target-knots",
    "8",
    "--cap-knots",
    "4",
    "--population",
    "16",
    "--seed",
    "7",
];

fn optimise(out: &Path, evals: &str) -> std::process::Output {
    optimise_with(out, evals, &[])
}

/// [`optimise`] with `extra` options.
fn optimise_with(out: &Path, evals: &str, extra: &[&str]) -> std::process::Output {
    evlap()
        .args([
            "optimise",
            "scenarios/kv40-race.toml",
            "--evals",
            evals,
            "--out",
            out.to_str().unwrap(),
        ])
        .args(SMALL)
        .args(extra)
        .output()
        .unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("wall_time_s");
    v.as_object_mut().unwrap().remove("phase_s");
    v
}

/// The phases of a run's summary (`phase_s`): name, start and wall time, s.
fn phases(dir: &Path) -> Vec<(String, f64, f64)> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    v["phase_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["phase"].as_str().unwrap().to_string(),
                p["start_s"].as_f64().unwrap(),
                p["wall_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn same_seed_same_result_and_race_reproduces_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for d in [&a, &b] {
        let o = optimise(d, "800");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(summary(&a), summary(&b));
    // Where the time went: the bounds (the tightening beside the search), the search's phases.
    let p = phases(&a);
    let names: Vec<&str> = p.iter().map(|(n, _, _)| n.as_str()).collect();
    for want in [
        "bound: plain (10 m grid)",
        "bound: battery-aware",
        "search: swarm",
    ] {
        assert!(names.contains(&want), "{want} missing from {names:?}");
    }
    assert!(
        names.iter().any(|n| n.starts_with("bound: tightening")),
        "{names:?}"
    );
    let wall = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(a.join("summary.json")).unwrap(),
    )
    .unwrap()["wall_time_s"]
        .as_f64()
        .unwrap();
    for (n, start, w) in &p {
        assert!(
            *start >= 0.0 && *w >= 0.0 && start + w <= wall + 1e-6,
            "{n}: {start} + {w} > {wall}"
        );
    }
    let strategy = std::fs::read_to_string(a.join("best_strategy.toml")).unwrap();
    assert_eq!(
        strategy,
        std::fs::read_to_string(b.join("best_strategy.toml")).unwrap()
    );

    let s = summary(&a);
    for key in [
        "race_time_s",
        "attack_times_s",
        "attack_energy_wh",
        "bound_s",
        "gap",
        "evaluations",
        "seed",
    ] {
        assert!(s.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(s["attack_times_s"].as_array().unwrap().len(), 3);
    assert!(s["feasible"].as_bool().unwrap());
    // It beats the paper's thresholds with a constant target tuned to the same rules.
    assert!(s["race_time_s"].as_f64().unwrap() < s["baseline"]["race_time_s"].as_f64().unwrap());
    for f in [
        "convergence.csv",
        "targets.csv",
        "attack1_trace.csv",
        "attack3_trace.csv",
        "scenario.toml",
    ] {
        assert!(a.join(f).exists(), "{f}");
    }
    let targets = std::fs::read_to_string(a.join("targets.csv")).unwrap();
    assert!(
        targets.starts_with(
            "attack,distance_m,corner,target_speed_kmh,speed_kmh,gear,battery_current_a"
        )
    );
    assert!(targets.contains("Hairpin"));
    // one row per 100 m and per corner, for each attack
    assert!(targets.lines().count() > 3 * 58);

    // `evlap race` with the written strategy reproduces the summary, to the last bit.
    assert_race_reproduces(&a, &tmp.path().join("race"));
}

/// `evlap race` with the strategy `optimise` wrote into `run` reproduces every figure of its
/// summary, to the last bit (the race writes into `out`).
fn assert_race_reproduces(run: &Path, out: &Path) {
    let o = evlap()
        .args([
            "race",
            "scenarios/kv40-race.toml",
            "--strategy",
            run.join("best_strategy.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (raced, s) = (summary(out), summary(run));
    for (k, v) in raced.as_object().unwrap() {
        assert_eq!(Some(v), s.get(k), "{k}");
    }
}

#[test]
fn per_gear_thresholds_with_climb_sections_are_written_and_raced_back() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let o = optimise_with(
        &a,
        "400",
        &["--shifts", "per-gear-climbs", "--bound-solves", "0"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file: toml::Value =
        toml::from_str(&std::fs::read_to_string(a.join("best_strategy.toml")).unwrap()).unwrap();
    let shift = &file["shift"];
    // the three steepest climbs, each with its own rule, and a pair per gear outside them
    assert_eq!(shift["sections"].as_array().unwrap().len(), 3);
    let up: Vec<f64> = shift["up_rpm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect();
    assert_eq!(up.len(), 8);
    assert!(
        up.iter().any(|&u| u != up[0]),
        "one pair for all gears: {up:?}"
    );
    assert!(summary(&a)["feasible"].as_bool().unwrap());
    assert_race_reproduces(&a, &tmp.path().join("race"));
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, killed) = (tmp.path().join("whole"), tmp.path().join("killed"));
    let evals = "2400";
    let t0 = Instant::now();
    let o = optimise(&whole, evals);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let full_s = t0.elapsed().as_secs_f64();
    // The search's own time (the bound comes before it): the last row's elapsed_s.
    let search_s: f64 = std::fs::read_to_string(whole.join("convergence.csv"))
        .unwrap()
        .lines()
        .last()
        .and_then(|l| l.rsplit_once(',').map(|(_, t)| t.parse().unwrap()))
        .unwrap();

    // Start again, SIGKILL it once a few generations are checkpointed, then resume.
    let mut child = evlap()
        .args([
            "optimise",
            "scenarios/kv40-race.toml",
            "--evals",
            evals,
            "--out",
            killed.to_str().unwrap(),
        ])
        .args(SMALL)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ckpt = killed.join("checkpoint").join("swarm.checkpoint");
    let t0 = Instant::now();
    while !ckpt.exists() && t0.elapsed().as_secs_f64() < 600.0 {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs_f64(0.25 * search_s));
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run was meant to be killed before it ended ({full_s:.1} s run, {search_s:.1} s search)"
    );
    assert!(ckpt.exists());
    assert!(!killed.join("summary.json").exists());
    // The resumed run reads the bound back instead of solving it again: the same summary.
    assert!(killed.join("checkpoint").join("bound.bin").exists());

    let o = evlap()
        .args(["optimise", "--resume", killed.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(summary(&whole), summary(&killed));
    assert_eq!(
        std::fs::read_to_string(whole.join("best_strategy.toml")).unwrap(),
        std::fs::read_to_string(killed.join("best_strategy.toml")).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(whole.join("convergence.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect::<Vec<_>>(),
        std::fs::read_to_string(killed.join("convergence.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect::<Vec<_>>(),
    );
    // a fresh run into a folder that holds one is refused
    let o = optimise(&killed, "100");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
}

#[test]
fn the_paper_car_cannot_run_the_race_but_can_optimise_a_lap() {
    let tmp = tempfile::tempdir().unwrap();
    let o = evlap()
        .args([
            "optimise",
            "scenarios/ene1-suzuka.toml",
            "--out",
            tmp.path().join("race").to_str().unwrap(),
        ])
        .args(SMALL)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for n in [
        "infeasible",
        "battery_cutoff",
        "Wh more than this pack delivers",
        "--objective lap",
    ] {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    let lap = tmp.path().join("lap");
    let o = evlap()
        .args([
            "optimise",
            "scenarios/ene1-suzuka.toml",
            "--objective",
            "lap",
            "--evals",
            "500",
            "--out",
            lap.to_str().unwrap(),
        ])
        .args(SMALL)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&lap);
    assert_eq!(s["objective"], "lap");
    assert_eq!(s["attack_times_s"].as_array().unwrap().len(), 1);
    assert!(s["feasible"].as_bool().unwrap());
}

/// A wall-clock budget is the whole run's: under 50 s it buys the plain bound alone (no
/// tightening solves), and the search still ends with a strategy and a counted lap.
#[test]
fn a_short_time_budget_gets_the_plain_bound_and_still_a_strategy() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("short");
    let o = evlap()
        .args([
            "optimise",
            "scenarios/kv40-race.toml",
            "--objective",
            "lap",
            "--time",
            "5s",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(SMALL)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = summary(&out);
    assert_eq!(s["bound_tightened_solves"], 0, "{s}");
    assert!(s["bound_tightened_s"].is_null(), "{s}");
    // The reported bound is the better of the plain and the battery-aware one.
    let plain = s["bound_plain_s"].as_f64().unwrap();
    let battery = s["bound_battery_s"].as_f64().unwrap_or(0.0);
    assert_eq!(s["bound_s"].as_f64().unwrap(), plain.max(battery), "{s}");
    assert!(s["feasible"].as_bool().unwrap(), "{s}");
    assert!(s["race_time_s"].as_f64().unwrap() >= s["bound_s"].as_f64().unwrap());
    assert!(out.join("best_strategy.toml").exists());
}

/// `evlap pareto`: one row per budget, each search's race within its budget and above the
/// bound, and the bound falls as the budget grows.
#[test]
fn pareto_front_stays_above_its_bound_and_within_each_budget() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("front");
    let (code, _, stderr) = common::evlap(&[
        "pareto",
        "scenarios/kv40-race.toml",
        "--budgets-wh",
        "62,73",
        "--evals",
        "300",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let csv = std::fs::read_to_string(out.join("pareto.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("budget_wh,bound_s,race_time_s,energy_wh,feasible,gap")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|f| match f {
                    "true" => 1.0,
                    "false" => 0.0,
                    v => v.parse().unwrap(),
                })
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 2, "{csv}");
    for r in &rows {
        let (budget, bound, race, energy, feasible) = (r[0], r[1], r[2], r[3], r[4]);
        assert_eq!(feasible, 1.0, "{csv}");
        assert!(energy <= budget + 1e-9, "{csv}");
        assert!(bound < race, "{csv}");
        assert!((r[5] - (race / bound - 1.0)).abs() < 1e-9, "{csv}");
    }
    assert!(rows[1][1] < rows[0][1], "more energy, a lower bound: {csv}");
}

/// `evlap compare-gears`: the six strategies, each counted, each at or above the one bound that
/// holds any gear strategy, with the gap to it.
#[test]
fn compare_gears_rows_stay_above_the_one_bound_for_any_gears() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gears");
    let (code, stdout, stderr) = common::evlap(&[
        "compare-gears",
        "scenarios/kv40-race.toml",
        "--objective",
        "lap",
        "--evals",
        "200",
        "--climbs",
        "2",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("lower bound for any gear strategy"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("gears.csv")).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (feasible, race, bound, gap) = (
        col("feasible"),
        col("race_time_s"),
        col("bound_s"),
        col("gap"),
    );
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    let names: Vec<&str> = rows.iter().map(|r| &r[0]).collect();
    assert_eq!(
        names,
        [
            "paper",
            "global",
            "per_gear",
            "per_gear_jumps",
            "per_section",
            "hold_low_gear"
        ]
    );
    let num = |r: &csv::StringRecord, k: usize| -> f64 { r[k].parse().unwrap() };
    let b0 = num(&rows[0], bound);
    for r in &rows {
        let (t, b, g) = (num(r, race), num(r, bound), num(r, gap));
        assert_eq!(&r[feasible], "true", "{csv}");
        assert_eq!(b, b0, "one bound for every row: {csv}");
        assert!(b < t, "{csv}");
        assert!((g - (t / b - 1.0)).abs() < 1e-9, "{csv}");
    }
}
