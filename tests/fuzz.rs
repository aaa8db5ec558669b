//! Hostile input: property-based mutation of the shipped scenarios (Ene-1 and L7), a strategy
//! file and the tables the scenarios name. Whatever the mutation, evlap does not panic, every
//! number in its results is finite, and the binary exits 0, 1 or 2.
//!
//! Each case takes one base file, applies one to three mutations (a number replaced by 0, −1,
//! 1e308, 1e-300, nan, inf, a huge integer, …; a cell made non-numeric; a key or row dropped,
//! duplicated or swapped with another; the file cut after a line) and then, in-process under
//! `catch_unwind`: loads and validates it and, if it loads, simulates it (a lap or a race, or the
//! L7 cycle) with the time limit cut to a few thousand steps. One case in eight also runs the
//! binary on the same files (`simulate`, `race` or `cycle`) and reads every result file back.
//!
//! `EVLAP_FUZZ_CASES` sets the number of cases (default 256) and `EVLAP_FUZZ_SEED` the random
//! seed (default a fixed one, so that a CI run is reproducible; `random` draws a new one and the
//! test prints it; docs/validation.md, Fuzzing).

mod common;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use evlap::io::Scenario;
use evlap::io::l7_scenario::L7Scenario;
use evlap::io::strategy_file::{load_strategy, strategy_toml};
use evlap::sim::plan::{AttackPlan, KnotProfile, RaceStrategy};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};

/// Numbers a mutation puts in place of a number.
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "99999999999999999999",
    "1e-9",
    "0.5",
    "2",
    "1e6",
];

/// Text a mutation puts in place of a number (a cell made non-numeric, a value of another type).
const GARBAGE: &[&str] = &["x", "", "\"text\"", "1,2", "--", "1e", "0x10", "[]", "true"];

/// The files a case may mutate: (scenario it runs, file mutated). A `.csv` lives in `data/`.
const BASES: &[(&str, &str)] = &[
    ("kv40-race.toml", "kv40-race.toml"),
    ("ene1-suzuka.toml", "ene1-suzuka.toml"),
    ("kv40-top.toml", "kv40-top.toml"),
    ("l7-wltp1.toml", "l7-wltp1.toml"),
    ("kv40-race.toml", "strategy.toml"),
    ("kv40-race.toml", "motor_map_maxon_re65_48v.csv"),
    ("kv40-race.toml", "nimh_aa_cell_representative.csv"),
    ("kv40-race.toml", "suzuka_derived_elevation_profile.csv"),
    ("kv40-race.toml", "suzuka_derived_corners.csv"),
    ("kv40-race.toml", "suzuka_tumftm_raceline.csv"),
    ("l7-wltp1.toml", "wltc_class1.csv"),
    ("l7-wltp1.toml", "li_ion_18650_nmc_ocv.csv"),
    ("l7-wltp1.toml", "pmsm_15kw_efficiency_representative.csv"),
];

/// Steps an in-process Ene-1 lap may take (the time limit is cut to this many steps).
const MAX_LAP_STEPS: f64 = 20_000.0;
/// Steps above which a case is not simulated (the binary would run them all).
const MAX_RUN_STEPS: f64 = 100_000.0;
/// Seconds of the WLTC cycle the L7 base drives (the cycle is cut to its first minute).
const CYCLE_S: usize = 60;

#[derive(Debug, Clone)]
enum Mutation {
    /// The `at`-th number becomes `NUMBERS[value]`.
    Number { at: usize, value: usize },
    /// The `at`-th number becomes `GARBAGE[text]`.
    Garbage { at: usize, text: usize },
    /// The `at`-th content line is removed (a key or a row dropped).
    Drop { at: usize },
    /// The `at`-th content line is written twice (a key or a row duplicated).
    Duplicate { at: usize },
    /// Two content lines change places (rows shuffled, keys moved to another table).
    Swap { a: usize, b: usize },
    /// The file ends after its `at`-th content line (a table cut short).
    Cut { at: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), 0..NUMBERS.len()).prop_map(|(at, value)| Mutation::Number { at, value }),
        1 => (any::<usize>(), 0..GARBAGE.len()).prop_map(|(at, text)| Mutation::Garbage { at, text }),
        1 => any::<usize>().prop_map(|at| Mutation::Drop { at }),
        1 => any::<usize>().prop_map(|at| Mutation::Duplicate { at }),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap { a, b }),
        1 => any::<usize>().prop_map(|at| Mutation::Cut { at }),
    ]
}

/// Byte spans of the numbers in `text` outside `#` comments.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut line_start = 0;
    for line in text.split_inclusive('\n') {
        let code = &line[..line.find('#').unwrap_or(line.len())];
        let b = code.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let starts = b[i].is_ascii_digit()
                || (matches!(b[i], b'-' | b'+' | b'.')
                    && b.get(i + 1).is_some_and(|c| c.is_ascii_digit()));
            let free = i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b"_.-".contains(&b[i - 1]));
            if starts && free {
                let mut j = i + 1;
                while j < b.len()
                    && (b[j].is_ascii_digit()
                        || b[j] == b'.'
                        || ((b[j] == b'e' || b[j] == b'E') && j + 1 < b.len())
                        || ((b[j] == b'-' || b[j] == b'+') && matches!(b[j - 1], b'e' | b'E')))
                {
                    j += 1;
                }
                spans.push((line_start + i, line_start + j));
                i = j;
            } else {
                i += 1;
            }
        }
        line_start += line.len();
    }
    spans
}

/// `text` with `m` applied.
fn apply(text: &str, m: &Mutation) -> String {
    let replace = |at: usize, with: &str| {
        let spans = numbers(text);
        if spans.is_empty() {
            return text.to_string();
        }
        let (s, e) = spans[at % spans.len()];
        format!("{}{}{}", &text[..s], with, &text[e..])
    };
    let mut lines: Vec<&str> = text.lines().collect();
    let content: Vec<usize> = (0..lines.len())
        .filter(|&i| {
            let l = lines[i].trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .collect();
    if content.is_empty() {
        return text.to_string();
    }
    let pick = |at: usize| content[at % content.len()];
    match *m {
        Mutation::Number { at, value } => return replace(at, NUMBERS[value]),
        Mutation::Garbage { at, text } => return replace(at, GARBAGE[text]),
        Mutation::Drop { at } => {
            lines.remove(pick(at));
        }
        Mutation::Duplicate { at } => {
            let i = pick(at);
            lines.insert(i, lines[i]);
        }
        Mutation::Swap { a, b } => lines.swap(pick(a), pick(b)),
        Mutation::Cut { at } => lines.truncate(pick(at) + 1),
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

/// The pristine files every case starts from: the shipped scenarios and tables (the WLTC cycle
/// cut to its first minute) and a strategy file for kv40-race.
struct Pristine {
    files: Vec<(String, String)>,
}

impl Pristine {
    fn new() -> Self {
        let root = common::root().join("scenarios");
        let mut files = Vec::new();
        for (_, name) in BASES {
            if *name == "strategy.toml" {
                continue;
            }
            let path = if name.ends_with(".csv") {
                root.join("data").join(name)
            } else {
                root.join(name)
            };
            let mut text = std::fs::read_to_string(&path).unwrap();
            if *name == "wltc_class1.csv" {
                text = text
                    .lines()
                    .take(CYCLE_S + 2)
                    .map(|l| format!("{l}\n"))
                    .collect();
            }
            files.push((name.to_string(), text));
        }
        let sc = common::shipped("kv40-race.toml");
        let lap = sc.track.length_m;
        let knots = evlap::opt::strategy::even_knots(lap, 5);
        let s = RaceStrategy {
            shift: sc.strategy.shift.clone(),
            target: KnotProfile {
                distance_m: knots.clone(),
                values: vec![12.0, 13.0, 12.5, 13.5, 12.0],
            },
            current_cap: Some(KnotProfile {
                distance_m: evlap::opt::strategy::even_knots(lap, 3),
                values: vec![5.0, 4.5, 5.0],
            }),
            attacks: vec![
                AttackPlan::default(),
                AttackPlan {
                    speed_scale: 0.98,
                    cap_scale: 1.0,
                    target_mps: None,
                    cap_a: None,
                    sections: None,
                },
                AttackPlan {
                    speed_scale: 1.0,
                    cap_scale: 0.95,
                    target_mps: Some(vec![11.0, 12.0, 12.0, 12.5, 11.5]),
                    cap_a: None,
                    sections: None,
                },
            ],
        };
        files.push(("strategy.toml".into(), strategy_toml(&s, "fuzz base")));
        Self { files }
    }

    /// Writes every file into `dir` (tables under `dir/data`), `name` as `text`.
    fn write(&self, dir: &Path, name: &str, text: &str) {
        std::fs::create_dir_all(dir.join("data")).unwrap();
        for (n, t) in &self.files {
            let body = if n == name { text } else { t };
            let p = if n.ends_with(".csv") {
                dir.join("data").join(n)
            } else {
                dir.join(n)
            };
            std::fs::write(p, body).unwrap();
        }
    }

    fn text(&self, name: &str) -> &str {
        &self.files.iter().find(|(n, _)| n == name).unwrap().1
    }
}

/// A JSON value with every number finite and no `null` outside the keys that may be absent.
fn check_json(v: &serde_json::Value, at: &str) -> Result<(), String> {
    const OPTIONAL: &[&str] = &["violation", "note"];
    match v {
        serde_json::Value::Null if OPTIONAL.iter().any(|k| at.ends_with(k)) => Ok(()),
        serde_json::Value::Null => Err(format!("null at {at}")),
        serde_json::Value::Number(n) if !n.as_f64().is_some_and(f64::is_finite) => {
            Err(format!("non-finite number at {at}"))
        }
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .try_for_each(|(i, x)| check_json(x, &format!("{at}[{i}]"))),
        serde_json::Value::Object(o) => o
            .iter()
            .try_for_each(|(k, x)| check_json(x, &format!("{at}.{k}"))),
        _ => Ok(()),
    }
}

/// CSV text without a non-finite number in any cell.
fn check_csv(text: &str, what: &str) -> Result<(), String> {
    for (i, line) in text.lines().enumerate().skip(1) {
        if let Some(c) = line.split(',').find(|c| {
            let c = c.trim().to_ascii_lowercase();
            c.contains("nan") || c.contains("inf")
        }) {
            return Err(format!("{what}: row {}: cell {c:?}", i + 1));
        }
    }
    Ok(())
}

fn json_of<T: serde::Serialize>(v: &T, what: &str) -> Result<(), String> {
    check_json(&serde_json::to_value(v).unwrap(), what)
}

/// What an in-process case did, and whether the binary should run it too.
enum Loaded {
    /// Bad input, refused on load.
    Refused,
    /// Loaded and simulated (a few steps at most; the binary may run it).
    Ran,
    /// Loaded, too many steps to run the binary on.
    Long,
}

/// Loads and runs a case in-process; `Err` for a non-finite result.
fn in_process(dir: &Path, scenario: &str, mutated: &str) -> Result<Loaded, String> {
    let path = dir.join(scenario);
    if scenario.starts_with("l7") {
        let Ok(sc) = L7Scenario::load(&path) else {
            return Ok(Loaded::Refused);
        };
        let (t0, t1) = sc.driver.span_s();
        let steps = (t1 - t0) / sc.settings.step_s;
        if steps > 2.0 * (CYCLE_S as f64) / 0.005 {
            return Ok(Loaded::Long);
        }
        let run = evlap::l7::sim::run_cycle(&sc.car, &sc.driver, &sc.settings, &sc.start);
        json_of(&run.summary, "cycle summary")?;
        json_of(&run.ledger, "cycle ledger")?;
        let (names, cols): (Vec<&str>, Vec<&[f64]>) = run.trace.columns().into_iter().unzip();
        check_csv(
            &evlap::io::results::columns_csv(&names, &cols).map_err(|e| e.to_string())?,
            "cycle trace",
        )?;
        return Ok(Loaded::Ran);
    }
    let Ok(mut sc) = Scenario::load(&path) else {
        return Ok(Loaded::Refused);
    };
    let long = sc.sim.time_limit_s / sc.sim.dt_s > MAX_RUN_STEPS;
    sc.sim.time_limit_s = sc.sim.time_limit_s.min(MAX_LAP_STEPS * sc.sim.dt_s);
    let kernel = sc.kernel();
    if mutated == "strategy.toml" {
        let mut rules = sc.race;
        rules.attacks = rules.attacks.min(3);
        let Ok(s) = load_strategy(
            &dir.join("strategy.toml"),
            sc.car.drivetrain.gears(),
            sc.track.length_m,
            rules.attacks,
        ) else {
            return Ok(Loaded::Refused);
        };
        let (runs, outcome) = evlap::sim::race::run_race(
            &sc.car,
            &sc.track,
            &kernel,
            &sc.car.params,
            &s.attack_strategies(),
            &rules,
        );
        json_of(&outcome, "race outcome")?;
        for r in &runs {
            let text = evlap::io::results::trace_csv(&r.trace).map_err(|e| e.to_string())?;
            check_csv(&text, "attack trace")?;
        }
    } else {
        let start = sc.start_with(
            sc.start.soc,
            sc.start.breaker,
            &sc.strategy.target_speed_mps,
        );
        let run = evlap::sim::run_lap(
            &sc.car,
            &sc.track,
            &kernel,
            &sc.car.params,
            &sc.strategy,
            &start,
        );
        json_of(&run.summary, "lap summary")?;
        let text = evlap::io::results::trace_csv(&run.trace).map_err(|e| e.to_string())?;
        check_csv(&text, "lap trace")?;
    }
    Ok(if long { Loaded::Long } else { Loaded::Ran })
}

/// Runs the binary on a case: exit code 0, 1 or 2, no panic, every result file finite.
fn binary(dir: &Path, scenario: &str, mutated: &str) -> Result<(), String> {
    let out = dir.join("out");
    let sc = dir.join(scenario);
    let strategy = dir.join("strategy.toml");
    let mut args: Vec<&str> = Vec::new();
    if scenario.starts_with("l7") {
        args.push("cycle");
    } else if mutated == "strategy.toml" {
        args.extend(["race", "--strategy", strategy.to_str().unwrap()]);
    } else {
        args.push("simulate");
    }
    args.extend([
        sc.to_str().unwrap(),
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (code, _stdout, err) = common::evlap(&args);
    if !(0..=2).contains(&code) || err.contains("panicked") {
        return Err(format!("evlap {args:?}: exit {code}: {err}"));
    }
    if code == 2 && err.trim_end().lines().count() != 1 {
        return Err(format!("bad input in more than one line: {err}"));
    }
    let files: Vec<PathBuf> = std::fs::read_dir(&out)
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    for f in files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".json") {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap())
                .map_err(|e| format!("{name}: {e}"))?;
            check_json(&v, &name)?;
        } else if name.ends_with(".csv") {
            check_csv(&std::fs::read_to_string(&f).unwrap(), &name)?;
        }
    }
    Ok(())
}

fn cases() -> u32 {
    std::env::var("EVLAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

/// The seed CI runs with, so that its cases are the same on every machine and every run.
const DEFAULT_SEED: u64 = 20_261_221;

/// `EVLAP_FUZZ_SEED`: a number, or `random` for a seed drawn now (printed, to replay a failure).
fn seed() -> u64 {
    match std::env::var("EVLAP_FUZZ_SEED").as_deref() {
        Err(_) => DEFAULT_SEED,
        Ok("random") => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(DEFAULT_SEED, |d| d.as_nanos() as u64),
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("EVLAP_FUZZ_SEED={v}: not a number nor `random`")),
    }
}

#[test]
fn hostile_input_never_panics_and_results_stay_finite() {
    let pristine = Pristine::new();
    let counter = AtomicUsize::new(0);
    let spawned = AtomicUsize::new(0);
    let [refused, ran, long] = [(); 3].map(|_| AtomicUsize::new(0));
    let seed = seed();
    eprintln!("fuzz: seed {seed} (EVLAP_FUZZ_SEED={seed} replays this run)");
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        max_shrink_iters: 256,
        ..Config::default()
    });
    let strategy = (0..BASES.len(), proptest::collection::vec(mutation(), 1..=3));
    runner
        .run(&strategy, |(base, mutations)| {
            let (scenario, mutated) = BASES[base];
            let mut text = pristine.text(mutated).to_string();
            for m in &mutations {
                text = apply(&text, m);
            }
            let dir = tempfile::tempdir().unwrap();
            pristine.write(dir.path(), mutated, &text);
            let loaded = catch_unwind(AssertUnwindSafe(|| {
                in_process(dir.path(), scenario, mutated)
            }))
            .map_err(|_| TestCaseError::fail(format!("panic on {mutated}")))?
            .map_err(TestCaseError::fail)?;
            let n = counter.fetch_add(1, Ordering::Relaxed);
            match loaded {
                Loaded::Refused => &refused,
                Loaded::Ran => &ran,
                Loaded::Long => &long,
            }
            .fetch_add(1, Ordering::Relaxed);
            if n.is_multiple_of(8) && !matches!(loaded, Loaded::Long) {
                spawned.fetch_add(1, Ordering::Relaxed);
                binary(dir.path(), scenario, mutated).map_err(TestCaseError::fail)?;
            }
            Ok(())
        })
        .unwrap();
    let n = |a: &AtomicUsize| a.load(Ordering::Relaxed);
    eprintln!(
        "fuzz: {} cases in-process ({} refused on load, {} simulated, {} loaded but not run in full), {} through the binary",
        n(&counter),
        n(&refused),
        n(&ran),
        n(&long),
        n(&spawned)
    );
    // The mutations reach the simulator, not only the parser.
    assert!(n(&ran) * 10 >= n(&counter), "too few cases loaded");
}

#[test]
fn the_mutations_find_what_they_name() {
    let t = "# 1 2 3\na = 1.5 # 7\nb = [2, -3e-2]\nname_48v = \"x_65\"\n";
    let spans: Vec<&str> = numbers(t).iter().map(|&(s, e)| &t[s..e]).collect();
    assert_eq!(spans, ["1.5", "2", "-3e-2"]);
    assert_eq!(
        apply(t, &Mutation::Number { at: 1, value: 5 }),
        t.replace("[2,", "[nan,")
    );
    assert_eq!(
        apply(t, &Mutation::Drop { at: 0 }),
        "# 1 2 3\nb = [2, -3e-2]\nname_48v = \"x_65\"\n"
    );
    assert_eq!(
        apply(t, &Mutation::Cut { at: 1 }),
        "# 1 2 3\na = 1.5 # 7\nb = [2, -3e-2]\n"
    );
    assert!(
        apply(t, &Mutation::Duplicate { at: 2 })
            .ends_with("name_48v = \"x_65\"\nname_48v = \"x_65\"\n")
    );
}

#[test]
fn the_checks_see_non_finite_results() {
    let v = serde_json::json!({"a": {"lap_time_s": 1.0, "soc_end": null}, "violation": null});
    assert_eq!(check_json(&v, "s").unwrap_err(), "null at s.a.soc_end");
    assert!(check_json(&serde_json::json!({"violation": null, "x": [1, 2]}), "s").is_ok());
    assert!(check_csv("a,b\n1,2\n3,NaN\n", "t").is_err());
    assert!(check_csv("a,b\n1,-inf\n", "t").is_err());
    assert!(check_csv("a,b\n1,2e-3\n", "t").is_ok());
}

// Found by this test (EVLAP_FUZZ_CASES=4000): a WLTC speed cell of 1e308 km/h loaded and made
// `rms_speed_error_kmh` infinite (`null` in summary.json). The cycle's speeds now lie in
// [0, 300] km/h, the cruise speed's range.
#[test]
fn regression_a_cycle_speed_of_1e308_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::write(dir.path(), "c.csv", "time_s,speed_kmh\n0,0\n1,1e308\n2,0\n");
    let e = evlap::io::l7_scenario::read_cycle(&p)
        .unwrap_err()
        .to_string();
    for n in ["c.csv", "speed_kmh", "[0, 300]"] {
        assert!(e.contains(n), "{n:?} not in {e}");
    }
    let p = common::write(dir.path(), "ok.csv", "time_s,speed_kmh\n0,0\n1,300\n");
    assert!(evlap::io::l7_scenario::read_cycle(&p).is_ok());
}
