//! `evlap card`: the driver's card of a result folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use evlap::io::results::{write_atomic, write_json};
use evlap::io::strategy_file::load_strategy;
use evlap::io::{InputError, Scenario};
use evlap::report::card::{CardSettings, build_card, card_html};
use evlap::report::format::mmss;
use evlap::report::race::RaceFigures;
use evlap::report::robust::{PlanOdds, RobustInput};

use super::robust::{PlanFigures, RobustSummary};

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
/// (optimise), or --scenario; it must be the one the folder's scenario.toml copies. If the
/// folder's summary.json has a `robust` table (`optimise --robust`), every page shows the
/// plan's P(count) on the sampled cars with its interval, the other plan's, and what the driver
/// should watch (from the plan's strongest failure drivers). A missing or damaged summary.json
/// or scenario.toml is exit 2.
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
    /// Make the card of robust_strategy.toml (`optimise --robust`) instead of best_strategy.toml.
    #[arg(long)]
    robust: bool,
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
    let copy = dir.join("scenario.toml");
    let text = read_input(
        &copy,
        "missing: a result folder keeps a copy of its scenario",
    )?;
    if let Err(e) = text.parse::<toml::Table>() {
        return Err(InputError::file(&copy, format!("damaged, not TOML: {e}")).into());
    }
    let sc = Scenario::load(&path)?;
    if text != sc.text {
        return Err(InputError::file(
            &copy,
            format!(
                "differs from {}, the scenario given: pass the one the result was made with to --scenario",
                path.display()
            ),
        )
        .into());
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
    let names: &[&str] = if a.robust {
        &["robust_strategy.toml"]
    } else {
        &["best_strategy.toml", "strategy.toml"]
    };
    let strategy_path = names
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.exists())
        .with_context(|| {
            format!(
                "{}: no {}: not a folder of `evlap optimise`{} or `evlap race`",
                dir.display(),
                names.join(" or "),
                if a.robust { " --robust" } else { "" }
            )
        })?;
    let sc = scenario_of(dir, a.scenario.as_deref())?;
    let summary = read_summary(dir)?;
    let rules = if summary.objective == "lap" {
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
        robust: summary
            .robust
            .as_ref()
            .map(|r| robust_input(r, &strategy_path)),
    };
    let mut card = build_card(&sc, &plan, &rules, &note, &settings)?;
    card.result_dir = dir.display().to_string();
    card.date = today();
    // The folder's race time of this plan: the summary's for the optimum, the robust table's
    // nominal time for the robust plan.
    let t = match (&summary.robust, is_robust_plan(&strategy_path)) {
        (Some(r), true) => r.robust.nominal_time_s,
        _ => summary.figures.race_time_s,
    };
    if (t - card.race_time_s).abs() > 1e-6 * t.abs().max(1.0) {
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

/// What the card reads of `summary.json`, through the types that write it: the race figures
/// (`RaceFigures`, flattened into the summary), the objective, and `optimise --robust`'s table.
#[derive(Debug, serde::Deserialize)]
struct FolderSummary {
    /// `race` or `lap`.
    objective: String,
    #[serde(flatten)]
    figures: RaceFigures,
    #[serde(default)]
    robust: Option<RobustSummary>,
}

/// Reads the folder's `summary.json`: missing, unreadable or damaged is bad input (exit 2).
fn read_summary(dir: &Path) -> anyhow::Result<FolderSummary> {
    let path = dir.join("summary.json");
    let text = read_input(
        &path,
        "missing: not a folder of `evlap optimise` or `evlap race`",
    )?;
    serde_json::from_str(&text).map_err(|e| InputError::file(&path, format!("damaged: {e}")).into())
}

/// Whether the card is made from the robust plan.
fn is_robust_plan(strategy: &Path) -> bool {
    strategy.file_name().and_then(|n| n.to_str()) == Some("robust_strategy.toml")
}

/// The card's robust figures: the printed plan's odds and failure drivers, and the other's.
fn robust_input(r: &RobustSummary, strategy: &Path) -> RobustInput {
    let odds = |name: &str, f: &PlanFigures| PlanOdds {
        plan: name.to_string(),
        p_count: f.p_count,
        p_count_ci: f.p_count_ci,
        nominal_time_s: f.nominal_time_s,
    };
    let (det, rob) = (
        odds("best_strategy.toml, the optimum", &r.deterministic),
        odds("robust_strategy.toml, the robust plan", &r.robust),
    );
    let (plan, drivers, other) = if is_robust_plan(strategy) {
        (rob, r.robust.drivers.clone(), det)
    } else {
        (det, r.deterministic.drivers.clone(), rob)
    };
    RobustInput {
        plan,
        drivers,
        other: Some(other),
        cars: r.out_of_sample_cars,
        finish_prob: r.finish_prob,
    }
}

/// A file of the folder as text: missing (`missing` says why it should be there) or unreadable
/// is bad input naming it.
fn read_input(path: &Path, missing: &str) -> Result<String, InputError> {
    std::fs::read_to_string(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            InputError::file(path, missing)
        } else {
            InputError::file(path, e.to_string())
        }
    })
}
