//! The driver's card: every action row (card.json, and its words in card.html) against the race
//! simulated again here, the page's frame (one A4 page per attack, date, scenario, folder, race
//! time), the recovery rules against a scalar re-run of the race they recommend; and the race
//! from a carried state, on which the rules rest.

mod common;

use common::evlap;

use std::path::{Path, PathBuf};

use evlap::io::strategy_file::{load_strategy, strategy_toml};
use evlap::opt::baseline::constant_strategy;
use evlap::sim::batch::{ParamBatch, StrategyBatch};
use evlap::sim::race::{RaceRules, run_race};
use evlap::sim::resume::{Carried, run_race_batch_from, run_race_from};

const PLAN_KMH: f64 = 42.0;

/// A race folder of `evlap race` with the paper's thresholds, a constant 42 km/h and the 5 A
/// cap (it counts: ≈ 29 min, SOC ≈ 0.17 at the end), and its card.
fn race_and_card(dir: &Path) -> PathBuf {
    let sc = common::shipped("kv40-race.toml");
    let plan = constant_strategy(
        &sc.strategy.shift,
        sc.track.length_m,
        PLAN_KMH / 3.6,
        5.0,
        3,
    );
    let file = common::write(dir, "plan.toml", &strategy_toml(&plan, "constant 42 km/h"));
    let race = dir.join("race");
    let (code, _, err) = evlap(&[
        "race",
        "scenarios/kv40-race.toml",
        "--strategy",
        file.to_str().unwrap(),
        "--no-plots",
        "--out",
        race.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = evlap(&[
        "card",
        race.to_str().unwrap(),
        "--scenario",
        "scenarios/kv40-race.toml",
        "--recovery-grid",
        "5",
        "--recovery-rounds",
        "4",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("driver's card"), "{out}");
    race
}

/// Every text of the strip prints at 8 pt or more: the page's content is 210 mm less two 8 mm
/// margins wide, the strip spans it, so a font of `f` px in an SVG `w` px wide prints at
/// f · 194 / w mm.
fn assert_strip_text_prints_at_8_pt(strip: &str, html: &str) {
    assert!(html.contains("@page { size: A4 portrait; margin: 8mm; }"));
    assert!(html.contains(".strip svg { width: 100%;"));
    let attr = |tag: &str, name: &str| -> f64 {
        let key = format!("{name}=\"");
        let i = tag
            .find(&key)
            .unwrap_or_else(|| panic!("no {name} in {tag}"))
            + key.len();
        let j = tag[i..].find('"').unwrap() + i;
        tag[i..j].trim_end_matches("px").parse().unwrap()
    };
    let width_px = attr(&strip[..strip.find('>').unwrap()], "width");
    let mm_per_px = (210.0 - 2.0 * 8.0) / width_px;
    let sizes: Vec<f64> = strip
        .split("<text ")
        .skip(1)
        .map(|t| attr(&t[..t.find('>').unwrap()], "font-size"))
        .collect();
    assert!(sizes.len() > 20, "the strip's texts: {}", sizes.len());
    let smallest_pt = sizes.iter().copied().fold(f64::INFINITY, f64::min) * mm_per_px / 0.3528;
    assert!(
        smallest_pt >= 8.0,
        "the strip's smallest text prints at {smallest_pt:.1} pt"
    );
}

fn between<'a>(html: &'a str, a: &str, b: &str) -> &'a str {
    let i = html.find(a).unwrap_or_else(|| panic!("no {a:?}"));
    let j = html[i..].find(b).unwrap() + i;
    &html[i..j]
}

#[test]
fn the_card_lists_what_the_simulated_car_does() {
    let dir = tempfile::tempdir().unwrap();
    let race = race_and_card(dir.path());
    let html = std::fs::read_to_string(race.join("card.html")).unwrap();
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(race.join("card.json")).unwrap()).unwrap();
    let sc = common::shipped("kv40-race.toml");

    // One A4 page per attack, each with the date, scenario, folder and race time.
    assert!(html.contains("@page { size: A4 portrait"));
    assert!(html.contains("section.page { break-after: page; }"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(race.join("summary.json")).unwrap()).unwrap();
    let t = summary["race_time_s"].as_f64().unwrap();
    let pages: Vec<&str> = html.split("<section class=\"page\"").skip(1).collect();
    assert_eq!(pages.len(), 3);
    let date = card["date"].as_str().unwrap();
    assert_eq!(date.len(), 10, "{date}");
    for p in &pages {
        for s in [
            date,
            "kv40-race",
            race.to_str().unwrap(),
            &format!("({t:.1} s), counts"),
        ] {
            assert!(p.contains(s), "{s:?} on every page");
        }
        let strip = between(p, "<svg", "</svg>");
        assert!(strip.contains("speed, km/h") && strip.contains("T11"));
        assert_strip_text_prints_at_8_pt(strip, &html);
        // At least 10 pt for the table.
        assert!(html.contains("table.actions td, table.actions th { font-size: 10pt;"));
    }

    // A folder without `optimise --robust` shows no odds.
    assert!(!html.contains("P(count)") && !html.contains("class=\"robust\""));
    assert!(card.get("robust").is_none());

    // Every row against the simulated race, re-run here.
    let plan = load_strategy(&race.join("strategy.toml"), 8, sc.track.length_m, 3).unwrap();
    let k = sc.kernel();
    let (runs, _) = run_race(
        &sc.car,
        &sc.track,
        &k,
        &sc.car.params,
        &plan.attack_strategies(),
        &sc.race,
    );
    let mut kinds = std::collections::BTreeSet::new();
    for (a, page) in card["attacks"].as_array().unwrap().iter().enumerate() {
        let tr = &runs[a].trace;
        let rows = page["rows"].as_array().unwrap();
        let stretches: Vec<&serde_json::Value> = rows
            .iter()
            .filter(|r| r["action"]["kind"] != "shift")
            .collect();
        // The stretches cover the lap, one after the other.
        assert_eq!(stretches[0]["steps"][0], 0);
        assert_eq!(stretches.last().unwrap()["steps"][1], tr.len());
        for w in stretches.windows(2) {
            assert_eq!(w[0]["steps"][1], w[1]["steps"][0]);
        }
        for r in rows {
            let (i0, i1) = (
                r["steps"][0].as_u64().unwrap() as usize,
                r["steps"][1].as_u64().unwrap() as usize,
            );
            assert_eq!(r["start_m"].as_f64().unwrap(), tr.distance_m[i0]);
            let kind = r["action"]["kind"].as_str().unwrap();
            kinds.insert(kind.to_string());
            match kind {
                "hold_speed" => {
                    // As printed: to the km/h.
                    let v = r["action"]["speed_kmh"].as_f64().unwrap().round();
                    assert!(pages[a].contains(&format!("hold {v:.0} km/h")));
                    for i in i0..i1 {
                        let s = tr.speed_mps[i] * 3.6;
                        assert!(
                            (s - v).abs() <= 2.0,
                            "hold {v} km/h: {s} at {}",
                            tr.distance_m[i]
                        );
                    }
                }
                "coast" => {
                    for i in i0..i1 {
                        assert!(
                            tr.battery_current_a[i] <= 0.05,
                            "coast: {} A",
                            tr.battery_current_a[i]
                        );
                    }
                }
                "hold_current" => {
                    let hi = r["action"]["current_a"]
                        .as_f64()
                        .unwrap()
                        .max(r["action"]["to_a"].as_f64().unwrap());
                    for i in i0..i1 {
                        assert!(tr.battery_current_a[i] <= hi + 0.26, "hold ≤ {hi} A");
                    }
                }
                "brake" => assert!((i0..i1).any(|i| tr.brake_force_n[i] > 0.0)),
                "shift" => {}
                other => panic!("{other}"),
            }
        }
        // Every gear change of the plan is on the card, in a shift row that covers it.
        let mut changes = 0;
        for i in 1..tr.len() {
            if tr.gear[i] == tr.gear[i - 1] {
                continue;
            }
            changes += 1;
            let row = rows
                .iter()
                .find(|r| {
                    r["action"]["kind"] == "shift"
                        && r["steps"][0].as_u64().unwrap() as usize <= i
                        && i < r["steps"][1].as_u64().unwrap() as usize
                })
                .unwrap_or_else(|| {
                    panic!("attack {}: no shift row for {} m", a + 1, tr.distance_m[i])
                });
            let (f, t) = (&row["action"]["from"], &row["action"]["to"]);
            assert!(pages[a].contains(&format!("shift {f}→{t}")));
        }
        assert_eq!(
            changes, runs[a].summary.shifts,
            "the gear changes are the shifts"
        );
        assert!(changes > 0);
    }
    for k in ["hold_speed", "hold_current", "shift"] {
        assert!(kinds.contains(k), "{k} among {kinds:?}");
    }

    // Recovery rules on the pages of attacks 2 and 3, with both times.
    for p in &pages[1..] {
        assert!(p.contains("If the SOC is behind the plan"));
        assert_eq!(
            p.matches("holding the plan").count(),
            if p == &pages[1] { 2 } else { 4 }
        );
    }
    assert!(!pages[0].contains("If the SOC is behind the plan"));
}

#[test]
fn the_recovery_numbers_are_races_the_simulator_reproduces() {
    let dir = tempfile::tempdir().unwrap();
    let race = race_and_card(dir.path());
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(race.join("card.json")).unwrap()).unwrap();
    let sc = common::shipped("kv40-race.toml");
    let plan = load_strategy(&race.join("strategy.toml"), 8, sc.track.length_m, 3).unwrap();
    let k = sc.kernel();
    let (runs, _) = run_race(
        &sc.car,
        &sc.track,
        &k,
        &sc.car.params,
        &plan.attack_strategies(),
        &sc.race,
    );
    let markers = card["recovery"].as_array().unwrap();
    assert_eq!(markers.len(), 2);
    for m in markers {
        let after = m["after_attack"].as_u64().unwrap() as usize;
        let end = Carried::of(&runs[after - 1].end);
        assert_eq!(m["planned_soc"].as_f64().unwrap(), end.soc);
        for case in m["cases"].as_array().unwrap() {
            let deficit = case["soc_deficit"].as_f64().unwrap();
            let mut changed = plan.clone();
            for ch in case["changes"].as_array().unwrap() {
                let a = ch["attack"].as_u64().unwrap() as usize - 1;
                changed.attacks[a].speed_scale *= ch["speed_factor"].as_f64().unwrap();
                changed.attacks[a].cap_scale *= ch["cap_factor"].as_f64().unwrap();
            }
            let rules = RaceRules {
                attacks: 3 - after,
                ..sc.race
            };
            let (_, o) = run_race_from(
                &sc.car,
                &sc.track,
                &k,
                &sc.car.params,
                &changed.attack_strategies()[after..],
                &rules,
                Some(Carried {
                    soc: end.soc - deficit,
                    ..end
                }),
            );
            let reported = case["rest_time_s"].as_f64().unwrap();
            assert!(
                (o.total_time_s - reported).abs() < 1e-6,
                "after {after}, −{deficit}: {} s re-run, {reported} s on the card",
                o.total_time_s
            );
            assert_eq!(o.feasible(), case["feasible"].as_bool().unwrap());
            assert!(o.feasible(), "the recovery keeps the race counting");
        }
    }
}

#[test]
fn a_race_goes_on_from_a_carried_state_as_it_would_have() {
    let sc = common::shipped("kv40-race.toml");
    let plan = constant_strategy(&sc.strategy.shift, sc.track.length_m, 45.0 / 3.6, 5.5, 3);
    let strategies = plan.attack_strategies();
    let k = sc.kernel();
    let p = &sc.car.params;
    let (runs, full) = run_race(&sc.car, &sc.track, &k, p, &strategies, &sc.race);
    let rest = RaceRules {
        attacks: 2,
        ..sc.race
    };
    let from = Some(Carried::of(&runs[0].end));
    let (_, o) = run_race_from(&sc.car, &sc.track, &k, p, &strategies[1..], &rest, from);
    assert_eq!(o.attacks[..], full.attacks[1..]);
    // The batch simulator from the same state: the same races, bit for bit.
    let batches: Vec<StrategyBatch> = evlap::opt::strategy::StrategySpace {
        gears: 8,
        target_knots_m: vec![0.0, sc.track.length_m],
        speed_mps: (1.0, 30.0),
        cap_knots_m: vec![0.0, sc.track.length_m],
        cap_a: (0.0, 10.0),
        shift: evlap::opt::strategy::ShiftSpace::Fixed(sc.strategy.shift.clone()),
        attacks: 3,
        attack_scale: None,
    }
    .batches(&[vec![45.0 / 3.6, 45.0 / 3.6, 5.5, 5.5]])
    .unwrap();
    let refs: Vec<&StrategyBatch> = batches[1..].iter().collect();
    let (b, _) = run_race_batch_from(
        &sc.car,
        &sc.track,
        &k,
        &ParamBatch::uniform(p, 1),
        &refs,
        &rest,
        from,
    );
    assert_eq!(b[0], o);
    // A lower SOC carried in: the same attacks end lower.
    let lower = Some(Carried {
        soc: runs[0].end.soc - 0.05,
        ..Carried::of(&runs[0].end)
    });
    let (_, o2) = run_race_from(&sc.car, &sc.track, &k, p, &strategies[1..], &rest, lower);
    assert!(o2.attacks[0].soc_end < o.attacks[0].soc_end - 0.04);
}

#[test]
fn card_needs_a_result_folder_and_its_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, err) = evlap(&[
        "card",
        dir.path().to_str().unwrap(),
        "--scenario",
        "scenarios/kv40-race.toml",
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("no best_strategy.toml or strategy.toml"),
        "{err}"
    );
    // A folder that does not exist is bad input.
    let missing = dir.path().join("no-such-folder");
    let (code, _, err) = evlap(&["card", missing.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no such result folder"), "{err}");
    let race = race_and_card(dir.path());
    // A race folder has no run.json: the scenario must be named.
    let (code, _, err) = evlap(&["card", race.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("--scenario"), "{err}");
    // Its inputs are verified: a missing, empty or damaged summary.json or scenario.toml is
    // bad input, naming the file.
    let broken = dir.path().join("broken");
    for (file, text) in [
        ("summary.json", None),
        ("summary.json", Some("")),
        ("summary.json", Some("{")),
        ("scenario.toml", None),
        ("scenario.toml", Some("{")),
    ] {
        let _ = std::fs::remove_dir_all(&broken);
        std::fs::create_dir(&broken).unwrap();
        for f in ["strategy.toml", "summary.json", "scenario.toml"] {
            std::fs::copy(race.join(f), broken.join(f)).unwrap();
        }
        match text {
            None => std::fs::remove_file(broken.join(file)).unwrap(),
            Some(t) => std::fs::write(broken.join(file), t).unwrap(),
        }
        let (code, _, err) = evlap(&[
            "card",
            broken.to_str().unwrap(),
            "--scenario",
            "scenarios/kv40-race.toml",
        ]);
        assert_eq!(code, 2, "{file} {text:?}: {err}");
        assert!(
            err.contains(&broken.join(file).display().to_string()),
            "{file} {text:?} named: {err}"
        );
    }
    // Another scenario than the one the result copies.
    let (code, _, err) = evlap(&[
        "card",
        race.to_str().unwrap(),
        "--scenario",
        "scenarios/ene1-suzuka.toml",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("differs from"), "{err}");
}

/// A small `optimise --robust` folder: its card shows the printed plan's P(count) with its
/// interval from summary.json's `robust` table, the other plan's, and one or two things to
/// watch from the plan's failure drivers; `card --robust` prints the robust plan.
#[test]
fn a_robust_folder_puts_the_odds_and_what_to_watch_on_the_card() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("opt");
    let (code, _, err) = evlap(&[
        "optimise",
        "scenarios/kv40-race.toml",
        "--evals",
        "80",
        "--target-knots",
        "8",
        "--cap-knots",
        "4",
        "--population",
        "16",
        "--bound-solves",
        "0",
        "--robust",
        "--samples",
        "4",
        "--robust-evals",
        "16",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let r = &summary["robust"];
    for (flag, printed, other) in [
        (None, "deterministic", "robust"),
        (Some("--robust"), "robust", "deterministic"),
    ] {
        let mut args = vec![
            "card",
            out.to_str().unwrap(),
            "--recovery-grid",
            "3",
            "--recovery-rounds",
            "1",
            "--soc-deficits",
            "0.05",
        ];
        args.extend(flag);
        let (code, _, err) = evlap(&args);
        assert_eq!(code, 0, "{err}");
        let html = std::fs::read_to_string(out.join("card.html")).unwrap();
        let card: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("card.json")).unwrap()).unwrap();
        let p = &r[printed];
        let odds = |p: &serde_json::Value| {
            format!(
                "P(count) <b>{:.3}</b> (95 % interval {:.3}–{:.3})",
                p["p_count"].as_f64().unwrap(),
                p["p_count_ci"][0].as_f64().unwrap(),
                p["p_count_ci"][1].as_f64().unwrap()
            )
        };
        let pages: Vec<&str> = html.split("<section class=\"page\"").skip(1).collect();
        assert_eq!(pages.len(), 3);
        for page in &pages {
            let block = between(page, "<div class=\"robust\">", "</div>");
            let this = block
                .find(&odds(p))
                .unwrap_or_else(|| panic!("{printed}: {block}"));
            let that = block
                .find(&odds(&r[other]))
                .unwrap_or_else(|| panic!("{other}: {block}"));
            assert!(this < that, "the printed plan first: {block}");
            assert!(block.contains("2000 sampled cars"), "{block}");
        }
        // What to watch: one line per strongest driver (at most two), naming its parameter's
        // gauge, and card.json carries them.
        let drivers: Vec<&str> = p["drivers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_str().unwrap())
            .collect();
        let watch: Vec<&str> = card["robust"]["watch"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_str().unwrap())
            .collect();
        // At most two lines (two drivers on one gauge share one), each driver's figures on one.
        let top = &drivers[..drivers.len().min(2)];
        assert!(
            watch.is_empty() == top.is_empty() && watch.len() <= top.len(),
            "{watch:?} from {drivers:?}"
        );
        for d in top {
            let detail = d.split_once(": ").unwrap().1;
            assert!(watch.iter().any(|w| w.contains(detail)), "{d} in {watch:?}");
        }
        let breaker = top
            .iter()
            .any(|d| d.starts_with("breaker_") || d.starts_with("ambient_temperature_c"));
        assert_eq!(
            watch
                .iter()
                .any(|w| w.starts_with("watch the breaker heat in attack ")),
            breaker,
            "{watch:?}"
        );
        for w in &watch {
            assert!(w.starts_with("watch the "), "{w}");
            assert!(html.contains(&format!("<li>{w}</li>")), "{w} on the page");
        }
    }
}

#[test]
fn the_recovery_drives_each_attack_left_with_its_own_sections_and_caps() {
    use evlap::model::shift::{SectionRule, ShiftSection};
    use evlap::opt::recovery::{RecoverySettings, recovery_rules};

    let sc = common::shipped("kv40-race.toml");
    let lap = sc.track.length_m;
    let shared = constant_strategy(&sc.strategy.shift, lap, PLAN_KMH / 3.6, 5.0, 3);
    // The last attack holds gear 4 (0-based 3) over 1000-3000 m and its own 4.6 A cap.
    let mut own = shared.clone();
    own.attacks[2].sections = Some(vec![ShiftSection {
        start_m: 1000.0,
        end_m: 3000.0,
        rule: SectionRule {
            up_rpm: sc.strategy.shift.base.up_rpm[0],
            down_rpm: sc.strategy.shift.base.down_rpm[0],
            max_gear: 3,
        },
    }]);
    own.attacks[2].cap_a = Some(vec![4.6, 4.6]);
    own.check().unwrap();
    let k = sc.kernel();
    let p = &sc.car.params;
    let settings = RecoverySettings {
        soc_deficits: vec![0.02],
        grid_points: 2,
        refine_rounds: 1,
        ..RecoverySettings::default()
    };
    // The scalar race of the attacks after `after`, from the state `plan`'s race left there.
    let rest_race = |plan: &evlap::sim::plan::RaceStrategy, after: usize, deficit: f64| {
        let strategies = plan.attack_strategies();
        let (runs, _) = run_race(&sc.car, &sc.track, &k, p, &strategies, &sc.race);
        let end = Carried::of(&runs[after - 1].end);
        let rules = RaceRules {
            attacks: 3 - after,
            ..sc.race
        };
        let from = Carried {
            soc: end.soc - deficit,
            ..end
        };
        run_race_from(
            &sc.car,
            &sc.track,
            &k,
            p,
            &strategies[after..],
            &rules,
            Some(from),
        )
        .1
    };
    let recover = |plan: &evlap::sim::plan::RaceStrategy| {
        let (runs, _) = run_race(
            &sc.car,
            &sc.track,
            &k,
            p,
            &plan.attack_strategies(),
            &sc.race,
        );
        recovery_rules(&sc.car, &sc.track, &k, p, plan, &sc.race, &runs, &settings).unwrap()
    };
    let (with_own, with_shared) = (recover(&own), recover(&shared));
    assert_eq!(with_own.len(), 2);
    for (m, s) in with_own.iter().zip(&with_shared) {
        let after = m.after_attack;
        // Holding the plan is the race simulator's race of the attacks left, own sections and
        // caps included.
        let raced = rest_race(&own, after, 0.0);
        assert!(
            (m.planned_rest_time_s - raced.total_time_s).abs() < 1e-6,
            "after {after}: {} s in the recovery, {} s raced",
            m.planned_rest_time_s,
            raced.total_time_s
        );
        for c in &m.cases {
            let held = rest_race(&own, after, c.soc_deficit);
            assert!(
                (c.hold_time_s - held.total_time_s).abs() < 1e-6,
                "after {after}"
            );
            assert_eq!(c.hold_feasible, held.feasible());
            // The re-optimised race too, as the race simulator drives it.
            let mut changed = own.clone();
            for ch in &c.changes {
                changed.attacks[ch.attack - 1].speed_scale *= ch.speed_factor;
                changed.attacks[ch.attack - 1].cap_scale *= ch.cap_factor;
            }
            let re_run = rest_race(&changed, after, c.soc_deficit);
            assert!(
                (c.rest_time_s - re_run.total_time_s).abs() < 1e-6,
                "after {after}"
            );
        }
        // And it is not the shared strategy's race: the last attack's own plan matters.
        let shared_raced = rest_race(&shared, after, 0.0);
        assert!((s.planned_rest_time_s - shared_raced.total_time_s).abs() < 1e-6);
        assert!(
            (m.planned_rest_time_s - s.planned_rest_time_s).abs() > 0.5,
            "after {after}: {} s with the attack's own plan, {} s shared",
            m.planned_rest_time_s,
            s.planned_rest_time_s
        );
    }
}
