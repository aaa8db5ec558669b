//! `evlap assess`: Monte Carlo of a plan on the car's uncertainty.

use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};

use evlap::io::results::{CsvText, create_dir, default_out_dir, write_atomic};
use evlap::io::strategy_file::load_strategy;
use evlap::io::{InputError, Scenario};
use evlap::opt::assess::{ASSESS_CHUNK_CARS, Assessment, SampleRow, assess, failure_mode};
use evlap::plot::assess::{AssessPlot, plot_assessment};
use evlap::plot::picture_path;

use super::common;

/// Race a plan on many sampled cars (the scenario's `[uncertainty]`) and say how likely it is to
/// count.
///
/// Each sample is one car drawn from the uncertainty (breaker, cells, start SOC, ambient
/// temperature, mass, C_rr, C_d·A, wind per attack, driver), raced with the plan and the nominal
/// car's controller in the batch simulator. A race counts by what physically happens to that
/// car (a trip at 100 % of its own trip heat, a cut-off, a stall, the time limit or the SOC
/// reserve missed end it); the planning margin on the breaker's heat is reported, not applied.
/// Writes assess.json (P(count) with its Wilson 95 % interval, failure modes, P5/P50/P95 of
/// the race times that count, failure drivers), samples.csv (one row per car) and a picture.
/// Sample i of seed s is the same car on any number of threads.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML) with an [uncertainty] table.
    scenario: PathBuf,
    /// Strategy file (TOML), e.g. best_strategy.toml from `evlap optimise`.
    #[arg(long)]
    strategy: PathBuf,
    /// Sampled cars.
    #[arg(long, default_value_t = 2000)]
    samples: usize,
    /// Seed of the car stream.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print assess.json to stdout instead of the text report.
    #[arg(long)]
    json: bool,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    plots: common::PlotArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let sc = Scenario::load(&a.scenario)?;
    let u = sc.uncertainty.clone().ok_or_else(|| {
        InputError::at(
            &a.scenario,
            "uncertainty",
            "the scenario has no [uncertainty] table to sample",
        )
    })?;
    if a.samples == 0 {
        return Err(InputError::at(&a.scenario, "--samples", "must be ≥ 1").into());
    }
    let rules = sc.race;
    let strategy = load_strategy(
        &a.strategy,
        sc.car.drivetrain.gears(),
        sc.track.length_m,
        rules.attacks,
    )?;
    let bar = ProgressBar::new(a.samples as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} cars (left {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let started = std::time::Instant::now();
    let (report, rows) = assess(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &rules,
        &u,
        &strategy,
        a.seed,
        0,
        a.samples,
        ASSESS_CHUNK_CARS,
        &|done| bar.set_position(done as u64),
    )?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir("assess", &sc.file.name));
    create_dir(&out)?;
    common::json(&out, "assess.json", &report)?;
    write_samples(
        &out.join("samples.csv"),
        &u.column_names(rules.attacks),
        &rows,
    )?;
    if let Some(format) = a.plots.format() {
        let times: Vec<f64> = rows
            .iter()
            .filter(|r| r.race.outcome.feasible())
            .map(|r| r.race.outcome.total_time_s)
            .collect();
        let modes: Vec<(String, usize)> = report
            .failure_modes
            .iter()
            .map(|(k, v)| (k.clone(), *v))
            .collect();
        let top = report.drivers.first();
        plot_assessment(
            &AssessPlot {
                title: format!(
                    "{} — {} on {} cars: P(count) {:.1} %",
                    sc.file.name,
                    a.strategy.display(),
                    report.samples,
                    100.0 * report.p_count
                ),
                times_s: &times,
                failure_modes: &modes,
                driver: top.map(|d| {
                    (
                        d.parameter.as_str(),
                        d.decile_upper_value.as_slice(),
                        d.decile_failure_rate.as_slice(),
                    )
                }),
            },
            &picture_path(&out.join("assess.csv"), format),
        )?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report, secs);
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// samples.csv: index, the sampled values, outcome, race and attack times, breaker heat.
fn write_samples(
    path: &std::path::Path,
    names: &[String],
    rows: &[SampleRow],
) -> anyhow::Result<()> {
    let attacks = rows
        .iter()
        .map(|r| r.race.outcome.attacks.len())
        .max()
        .unwrap_or(0);
    let mut head = vec!["sample".to_string()];
    head.extend(names.iter().cloned());
    head.extend(["outcome", "counts", "race_time_s", "max_breaker_heat"].map(String::from));
    head.extend((1..=attacks).map(|a| format!("attack{a}_time_s")));
    let mut csv = CsvText::new(&head)?;
    for r in rows {
        let mut f = vec![r.index.to_string()];
        f.extend(r.values.iter().map(|v| v.to_string()));
        f.push(failure_mode(&r.race));
        f.push(r.race.outcome.feasible().to_string());
        f.push(r.race.outcome.total_time_s.to_string());
        f.push(r.race.max_breaker_heat.to_string());
        for k in 0..attacks {
            f.push(common::csv_field(
                r.race.outcome.attacks.get(k).map(|s| s.lap_time_s),
            ));
        }
        csv.row(&f)?;
    }
    write_atomic(path, csv.finish()?.as_bytes())?;
    Ok(())
}

fn print_report(r: &Assessment, secs: f64) {
    println!(
        "{} cars (seed {}) in {:.1} s ({:.0} cars/s, {:.2e} steps/s)",
        r.samples,
        r.seed,
        secs,
        r.samples as f64 / secs,
        r.steps as f64 / secs
    );
    println!(
        "P(count) {:.1} % (95 % interval {:.1}–{:.1} %)",
        100.0 * r.p_count,
        100.0 * r.p_count_ci[0],
        100.0 * r.p_count_ci[1]
    );
    let q = &r.time_quantiles_s;
    println!(
        "race time of the races that count: P5 {:.1} s, P50 {:.1} s, P95 {:.1} s",
        q.p5, q.p50, q.p95
    );
    println!(
        "breaker within the planning margin ({:.0} %): {} races; beyond it: {} ({} of them counted)",
        100.0 * r.margin,
        r.inside_margin,
        r.outside_margin,
        r.counted_outside_margin
    );
    if r.failure_modes.is_empty() {
        println!("failure modes: none");
    } else {
        println!("failure modes:");
        for (m, c) in &r.failure_modes {
            println!("  {m:<28} {c:>6}");
        }
    }
    println!("what drives failure (failure rate, lowest → highest decile):");
    for d in r.drivers.iter().take(5) {
        let rates: Vec<String> = d
            .decile_failure_rate
            .iter()
            .map(|x| format!("{:.0}", 100.0 * x))
            .collect();
        println!(
            "  {:<34} spread {:>5.1} %  fails when {:<4}  [{}] %",
            d.parameter,
            100.0 * d.spread,
            d.fails_when,
            rates.join(" ")
        );
    }
}
