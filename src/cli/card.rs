//! `evlap card`: the driver's card of a result folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use evlap::io::Scenario;
use evlap::io::results::{write_atomic, write_json};
use evlap::io::strategy_file::load_strategy;
use evlap::report::card::{CardSettings, build_card, card_html};
use evlap::report::format::mmss;

/// Make the driver's card of a result folder: card.html, one printable A4 page per attack.
///
/// RESULT_DIR is a folder written by `evlap optimise` (best_strategy.toml) or `evlap race`
/// (strategy.toml). The plan's race is simulated again, and each attack's page lists what the
/// driver does, stretch by stretch, as the simulated car does it: hold a speed, hold the current
/// (the ammeter figure), coast, brake to a speed, shift; with the car's speed and gear there and,
/// where it matters, the lap-time change of holding a speed --delta-kmh too low or too high
/// (re-simulated). Then recovery rules in the same terms: if the SOC after an attack is behind
/// the plan, what to do differently (the attacks left re-optimised from that state), with the
/// time cost of the rule and of holding the plan. Also writes card.json with every number. The scenario is the one in run.json
/// (optimise), or --scenario; it must be the one the folder's scenario.toml copies.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Result folder of `evlap optimise` or `evlap race`.
    result_dir: PathBuf,
    /// Scenario file the result was made with (default: the one named in run.json).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Output file (default: RESULT_DIR/card.html).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Speed error of the tolerance bands, km/h.
    #[arg(long, default_value_t = 1.0)]
    delta_kmh: f64,
    /// SOC deficits the recovery rules plan for, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0.02,0.05")]
    soc_deficits: Vec<f64>,
    /// Grid points per axis of the recovery search (then a pattern search).
    #[arg(long, default_value_t = 9)]
    recovery_grid: usize,
    /// Pattern-search rounds of the recovery search.
    #[arg(long, default_value_t = 8)]
    recovery_rounds: usize,
}

/// The scenario the folder was made with.
fn scenario_of(dir: &Path, given: Option<&Path>) -> anyhow::Result<Scenario> {
    let path = match given {
        Some(p) => p.to_path_buf(),
        None => {
            let run = dir.join("run.json");
            if !run.exists() {
                bail!(
                    "{}: no run.json to name the scenario (a folder of `evlap race`?): pass --scenario FILE",
                    dir.display()
                );
            }
            let v: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(&run).with_context(|| run.display().to_string())?,
            )
            .with_context(|| run.display().to_string())?;
            PathBuf::from(
                v.get("scenario")
                    .and_then(|s| s.as_str())
                    .with_context(|| format!("{}: no \"scenario\"", run.display()))?,
            )
        }
    };
    let sc = Scenario::load(&path)?;
    let copy = dir.join("scenario.toml");
    if let Ok(text) = std::fs::read_to_string(&copy)
        && text != sc.text
    {
        bail!(
            "{} differs from {}, the scenario the result was made with: pass that one with --scenario",
            path.display(),
            copy.display()
        );
    }
    Ok(sc)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let dir = &a.result_dir;
    if !dir.is_dir() {
        return Err(evlap::io::InputError::file(dir, "no such result folder").into());
    }
    anyhow::ensure!(a.delta_kmh > 0.0, "--delta-kmh must be > 0");
    anyhow::ensure!(
        a.soc_deficits.iter().all(|d| *d > 0.0 && *d < 1.0),
        "--soc-deficits must lie in (0, 1)"
    );
    let sc = scenario_of(dir, a.scenario.as_deref())?;
    let strategy_path = ["best_strategy.toml", "strategy.toml"]
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.exists())
        .with_context(|| {
            format!(
                "{}: no best_strategy.toml or strategy.toml: not a folder of `evlap optimise` or `evlap race`",
                dir.display()
            )
        })?;
    let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let objective = summary
        .as_ref()
        .and_then(|s| s.get("objective")?.as_str().map(String::from))
        .unwrap_or_else(|| "race".into());
    let rules = if objective == "lap" {
        sc.lap_rules()
    } else {
        sc.race
    };
    let plan = load_strategy(
        &strategy_path,
        sc.car.drivetrain.gears(),
        sc.track.length_m,
        rules.attacks,
    )?;
    let note = std::fs::read_to_string(&strategy_path)
        .ok()
        .and_then(|t| {
            t.lines().find_map(|l| {
                l.strip_prefix("note = ")
                    .map(|n| n.trim_matches('"').to_string())
            })
        })
        .unwrap_or_else(|| strategy_path.display().to_string());
    let settings = CardSettings {
        delta_mps: a.delta_kmh / 3.6,
        recovery: evlap::opt::recovery::RecoverySettings {
            soc_deficits: a.soc_deficits.clone(),
            grid_points: a.recovery_grid,
            refine_rounds: a.recovery_rounds,
            ..Default::default()
        },
    };
    let mut card = build_card(&sc, &plan, &rules, &note, &settings)?;
    card.result_dir = dir.display().to_string();
    card.date = today();
    if let Some(t) = summary
        .as_ref()
        .and_then(|s| s.get("race_time_s")?.as_f64())
        && (t - card.race_time_s).abs() > 1e-6 * t.abs().max(1.0)
    {
        bail!(
            "{}: the folder's summary says {:.3} s, its strategy re-runs to {:.3} s: the scenario or evlap changed since",
            dir.display(),
            t,
            card.race_time_s
        );
    }
    let out = a.out.clone().unwrap_or_else(|| dir.join("card.html"));
    write_atomic(&out, card_html(&card).as_bytes())?;
    write_json(&out.with_extension("json"), &card)?;
    println!(
        "{} — driver's card of {}: race {} ({:.1} s), {} attacks, rows {}",
        sc.file.name,
        strategy_path.display(),
        mmss(card.race_time_s),
        card.race_time_s,
        card.attacks.len(),
        card.attacks
            .iter()
            .map(|p| p.rows.len().to_string())
            .collect::<Vec<_>>()
            .join("/")
    );
    for m in &card.recovery {
        for c in &m.cases {
            println!(
                "  after attack {}, SOC {:.3} (plan − {:.3}): {:+.1} s{}",
                m.after_attack,
                c.soc_start,
                c.soc_deficit,
                m.loss_s(c),
                if c.feasible { "" } else { " (does not count)" }
            );
        }
    }
    println!(
        "wrote {} and {} in {:.1} s",
        out.display(),
        out.with_extension("json").display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Today's date (UTC), YYYY-MM-DD.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (y, m, d) = evlap::io::results::civil_from_days((secs / 86_400) as i64);
    format!("{y:04}-{m:02}-{d:02}")
}
