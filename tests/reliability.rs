//! Runs that must not go wrong quietly: `race` checks its inputs and fails a plan that does not
//! count; two runs on one folder; `--resume` of a robust extension and of changed settings.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::evlap;
use evlap::io::strategy_file::strategy_toml;
use evlap::opt::baseline::constant_strategy;

/// A constant-speed plan for kv40-race: `kmh` everywhere, capped at the breaker's 5 A.
fn plan(kmh: f64) -> String {
    let sc = common::shipped("kv40-race.toml");
    let s = constant_strategy(&sc.strategy.shift, sc.track.length_m, kmh / 3.6, 5.0, 3);
    strategy_toml(&s, "test plan")
}

fn race(scenario: &Path, strategy: &Path, out: &Path) -> (i32, String, String) {
    evlap(&[
        "race",
        scenario.to_str().unwrap(),
        "--strategy",
        strategy.to_str().unwrap(),
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ])
}

fn one_line_bad_input(code: i32, err: &str, needles: &[&str]) {
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err:?}");
    }
}

#[test]
fn race_refuses_a_missing_or_damaged_strategy_or_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let kv40 = common::write(
        dir.path(),
        "kv40.toml",
        &common::shipped_text_absolute("kv40-race.toml"),
    );
    let good = common::write(dir.path(), "plan.toml", &plan(40.0));
    let out = dir.path().join("out");

    let (code, _, err) = race(&kv40, &dir.path().join("nope.toml"), &out);
    one_line_bad_input(code, &err, &["nope.toml", "cannot read"]);

    let cut = plan(40.0);
    let cut = &cut[..cut.len() / 2];
    let damaged = common::write(dir.path(), "damaged.toml", cut);
    let (code, _, err) = race(&kv40, &damaged, &out);
    one_line_bad_input(code, &err, &["damaged.toml"]);

    let nan = common::write(
        dir.path(),
        "nan.toml",
        &plan(40.0).replacen("speed_mps = [", "speed_mps = [nan, ", 1),
    );
    let (code, _, err) = race(&kv40, &nan, &out);
    one_line_bad_input(code, &err, &["nan.toml", "target.speed_mps"]);

    let (code, _, err) = race(&dir.path().join("gone.toml"), &good, &out);
    one_line_bad_input(code, &err, &["gone.toml", "cannot read"]);

    let broken = common::write(dir.path(), "broken.toml", "{");
    let (code, _, err) = race(&broken, &good, &out);
    one_line_bad_input(code, &err, &["broken.toml"]);
    assert!(
        !out.join("summary.json").exists(),
        "no results on bad input"
    );
}

/// Races `plan` on kv40-race edited by `edit`: the exit code, stderr and summary.json.
fn race_edited(plan: &str, edit: impl Fn(String) -> String) -> (i32, String, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let sc = common::write(
        dir.path(),
        "s.toml",
        &edit(common::shipped_text_absolute("kv40-race.toml")),
    );
    let st = common::write(dir.path(), "plan.toml", plan);
    let out = dir.path().join("out");
    let (code, _, err) = race(&sc, &st, &out);
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .map(|t| serde_json::from_str(&t).unwrap())
        .unwrap_or(serde_json::Value::Null);
    (code, err, summary)
}

#[test]
fn race_on_a_plan_that_counts_exits_0() {
    let (code, err, summary) = race_edited(&plan(40.0), |t| t);
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary["attack_status"].as_array().unwrap().len(), 3);
}

#[test]
fn race_on_a_plan_that_does_not_count_exits_1_after_writing_its_results() {
    // The first attack ends at the time limit.
    let (code, err, summary) = race_edited(&plan(40.0), |t| {
        t.replace("time_limit_s = 3600.0", "time_limit_s = 60.0")
    });
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for n in ["does not count", "attack 1", "time_limit"] {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    assert!(summary.is_object(), "summary.json written");
    // Three attacks finish, but the reserve is missed.
    let (code, err, summary) = race_edited(&plan(40.0), |t| {
        t.replace("soc_reserve = 0.05", "soc_reserve = 0.9")
    });
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("below the reserve"), "{err}");
    assert_eq!(summary["attack_status"].as_array().unwrap().len(), 3);
}

/// A tiny single-lap search (about a second of work after its bound).
fn optimise_cmd(out: &Path, seed: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_evlap"));
    c.current_dir(common::root()).args([
        "optimise",
        "scenarios/kv40-race.toml",
        "--objective",
        "lap",
        "--bound-solves",
        "0",
        "--evals",
        "16",
        "--target-knots",
        "4",
        "--cap-knots",
        "2",
        "--population",
        "8",
        "--no-plots",
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ]);
    c
}

fn seed_of_strategy(dir: &Path) -> u64 {
    let text = std::fs::read_to_string(dir.join("best_strategy.toml")).unwrap();
    let note = text.lines().find(|l| l.starts_with("note")).unwrap();
    let tail = note.split("--seed ").nth(1).unwrap();
    tail.split_whitespace().next().unwrap().parse().unwrap()
}

fn seed_of_run(dir: &Path) -> u64 {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    v["seed"].as_u64().unwrap()
}

#[test]
fn two_runs_on_one_folder_one_proceeds_the_other_is_refused() {
    for round in 0..3 {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("D");
        // Both start at the same instant (as far as two spawns allow) on a folder that does not
        // exist yet.
        let mut a = optimise_cmd(&out, "1");
        let mut b = optimise_cmd(&out, "2");
        let pa = a
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let pb = b
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (oa, ob) = (
            pa.wait_with_output().unwrap(),
            pb.wait_with_output().unwrap(),
        );
        let codes = [oa.status.code(), ob.status.code()];
        let (winner, loser) = match codes {
            [Some(0), Some(2)] => (1, &ob),
            [Some(2), Some(0)] => (2, &oa),
            _ => panic!(
                "round {round}: exit codes {codes:?}: {} | {}",
                String::from_utf8_lossy(&oa.stderr),
                String::from_utf8_lossy(&ob.stderr)
            ),
        };
        let err = String::from_utf8_lossy(&loser.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(".evlap.lock"), "round {round}: {err}");
        assert!(err.contains("another evlap run"), "{err}");
        assert_eq!(seed_of_run(&out), winner, "round {round}");
        assert_eq!(seed_of_strategy(&out), winner, "round {round}");
        // A third run afterwards finds the run in the folder: bad input too.
        if round == 0 {
            let o = optimise_cmd(&out, "3").output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{err}");
            assert!(err.contains("holds a run already"), "{err}");
            assert_eq!(seed_of_run(&out), winner);
        }
    }
}

fn resume(dir: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec!["optimise", "--resume", dir.to_str().unwrap(), "--no-plots"];
    args.extend(extra);
    evlap(&args)
}

const ROBUST: [&str; 5] = ["--robust", "--samples", "2", "--robust-evals", "8"];

#[test]
fn resume_adds_a_robust_search_and_refuses_other_settings() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("D");
    let o = optimise_cmd(&out, "1").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let best = std::fs::read_to_string(out.join("best_strategy.toml")).unwrap();

    // The finished deterministic run gains a robust search: run.json and the manifest say so.
    let (code, _, err) = resume(&out, &ROBUST);
    assert_eq!(code, 0, "{err}");
    assert!(out.join("robust_strategy.toml").exists());
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["robust"]["samples"], 2);
    assert_eq!(run["robust"]["evals"], 8);
    // The deterministic result is the first session's.
    assert_eq!(
        std::fs::read_to_string(out.join("best_strategy.toml")).unwrap(),
        best
    );
    // It resumes again, with or without --robust (the same settings).
    let (code, _, err) = resume(&out, &[]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = resume(&out, &ROBUST);
    assert_eq!(code, 0, "{err}");

    // Other robust settings on the command line are refused.
    let (code, _, err) = resume(&out, &["--robust", "--samples", "3"]);
    one_line_bad_input(code, &err, &["run.json", "other settings", "--samples 2"]);

    // The search's own options cannot be given with --resume: the run's apply, so a changed
    // one would be silently ignored.
    for extra in [["--seed", "7"], ["--evals", "100"], ["--time", "1m"]] {
        let (code, _, err) = resume(&out, &extra);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(err.contains(extra[0]) && err.contains("--resume"), "{err}");
    }

    // A run.json changed by hand no longer matches the checkpoints.
    let changed = std::fs::read_to_string(out.join("run.json"))
        .unwrap()
        .replace("\"population\": 8", "\"population\": 9");
    std::fs::write(out.join("run.json"), changed).unwrap();
    let (code, _, err) = resume(&out, &[]);
    one_line_bad_input(code, &err, &["manifest.json", "other search settings"]);
}

#[test]
fn a_damaged_plan_is_named_by_its_own_error_not_by_the_attack_count() {
    // simulate --strategy reads a race's plan or a lap's; a three-attack plan with a scale of
    // 1e308 used to report "the race has 1 attacks, the file plans 3".
    let dir = tempfile::tempdir().unwrap();
    let mut s = plan(40.0);
    s = s.replacen("speed_scale = 1.0", "speed_scale = 1e308", 1);
    assert!(s.contains("1e308"), "{s}");
    let p = common::write(dir.path(), "p.toml", &s);
    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--strategy",
        p.to_str().unwrap(),
        "--no-plots",
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    one_line_bad_input(code, &err, &["p.toml", "attacks[0].speed_scale", "1e308"]);
}

#[test]
fn a_negative_gap_is_a_range_error() {
    let (code, _, err) = evlap(&["optimise", "scenarios/kv40-race.toml", "--gap", "-1"]);
    assert_eq!(code, 2, "{err}");
    // clap's own message: the error on its first line, then a pointer to --help.
    let first = err.lines().next().unwrap();
    for n in ["--gap", "[0, 10]", "-1"] {
        assert!(first.contains(n), "{n:?} not in {first:?}");
    }
}

/// Issue 24's problem P switches the breaker off with a trip multiple of 100 (the datasheets'
/// band is 1.01–1.45): the loader takes it, and refuses a multiple above its range by name.
#[test]
fn a_trip_multiple_of_100_switches_the_breaker_off_and_10000_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let base = common::shipped_text_absolute("kv40-race.toml");
    let with = |k: &str| {
        base.replace(
            "ultimate_trip_multiple = 1.2",
            &format!("ultimate_trip_multiple = {k}"),
        )
    };
    let p = dir.path().join("p.toml");
    std::fs::write(&p, with("100")).unwrap();
    let (code, _, err) = evlap(&["check", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    std::fs::write(&p, with("10000")).unwrap();
    let (code, _, err) = evlap(&["check", p.to_str().unwrap()]);
    one_line_bad_input(
        code,
        &err,
        &[
            "p.toml",
            "breaker.ultimate_trip_multiple",
            "[1, 1000]",
            "10000",
        ],
    );
}
