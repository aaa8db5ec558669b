//! What the race commands write and print: traces, the driver's table, the summary, the
//! pictures, and a race's outcome in a few lines.

use std::path::Path;

use anyhow::Context;
use evlap::io::Scenario;
use evlap::io::results::{CsvText, trace_csv, write_atomic, write_json};
use evlap::plot::convergence::read_convergence_csv;
use evlap::plot::lap::LapPlot;
use evlap::plot::{self, ImageFormat};
use evlap::report::race::{RaceFigures, TargetRow, target_table};
use evlap::sim::race::RaceOutcome;
use evlap::sim::{LapRun, LapSummary};

/// What `summary.json` of a race holds (optimise adds its search figures).
#[derive(Debug, serde::Serialize)]
pub struct RaceSummary<'a> {
    /// Scenario name.
    pub scenario: &'a str,
    /// Objective: `race` or `lap`.
    pub objective: &'a str,
    /// Race figures.
    #[serde(flatten)]
    pub figures: RaceFigures,
    /// Per attack: status.
    pub attack_status: Vec<&'static str>,
}

/// Writes a race's traces (`attack<N>_trace.csv`), the driver's table (`targets.csv`) and
/// returns the table.
pub fn write_race_files(
    dir: &Path,
    sc: &Scenario,
    runs: &[LapRun],
) -> anyhow::Result<Vec<TargetRow>> {
    for (a, r) in runs.iter().enumerate() {
        write_atomic(
            &dir.join(format!("attack{}_trace.csv", a + 1)),
            trace_csv(&r.trace)?.as_bytes(),
        )?;
    }
    let rows = target_table(&sc.track, runs, 100.0);
    let mut csv = CsvText::new([
        "attack",
        "distance_m",
        "corner",
        "target_speed_kmh",
        "speed_kmh",
        "gear",
        "battery_current_a",
    ])?;
    for r in &rows {
        csv.row([
            r.attack.to_string(),
            r.distance_m.to_string(),
            r.corner.clone(),
            format!("{:.1}", r.target_speed_kmh),
            format!("{:.1}", r.speed_kmh),
            r.gear.to_string(),
            format!("{:.2}", r.battery_current_a),
        ])?;
    }
    write_atomic(&dir.join("targets.csv"), csv.finish()?.as_bytes())?;
    write_atomic(&dir.join("scenario.toml"), sc.text.as_bytes()).context("copying the scenario")?;
    Ok(rows)
}

/// The race summary of an outcome.
pub fn race_summary<'a>(sc: &'a Scenario, objective: &'a str, o: &RaceOutcome) -> RaceSummary<'a> {
    RaceSummary {
        scenario: &sc.file.name,
        objective,
        figures: RaceFigures::of(o),
        attack_status: o.attacks.iter().map(|a| a.status.as_str()).collect(),
    }
}

/// Whether and how to draw the pictures of a result (`--no-plots`, `--png`).
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct PlotArgs {
    /// Do not draw pictures (by default an SVG next to each trace or convergence CSV).
    #[arg(long)]
    pub no_plots: bool,
    /// Draw the pictures as PNG instead of SVG.
    #[arg(long, conflicts_with = "no_plots")]
    pub png: bool,
}

impl PlotArgs {
    /// The picture format, or `None` without pictures.
    pub fn format(&self) -> Option<ImageFormat> {
        match (self.no_plots, self.png) {
            (true, _) => None,
            (false, true) => Some(ImageFormat::Png),
            (false, false) => Some(ImageFormat::Svg),
        }
    }
}

/// The title of a lap's picture: scenario, which lap, and how it went.
pub fn lap_title(sc: &Scenario, which: &str, s: &LapSummary) -> String {
    format!(
        "{} — {which}: {} ({:.1} s), {:.2} Wh, SOC {:.3} → {:.3}, {}",
        sc.file.name,
        evlap::report::format::mmss(s.lap_time_s),
        s.lap_time_s,
        s.energy_wh,
        s.soc_start,
        s.soc_end,
        s.status.as_str()
    )
}

/// Draws a lap's picture next to its trace CSV `csv` (if pictures are on).
pub fn plot_lap(
    csv: &Path,
    sc: &Scenario,
    run: &LapRun,
    title: String,
    plots: PlotArgs,
) -> anyhow::Result<()> {
    let Some(format) = plots.format() else {
        return Ok(());
    };
    let fig = LapPlot {
        title,
        trace: &run.trace,
        track: &sc.track,
        rated_current_a: Some(
            sc.car.breaker.rated_current_a * sc.car.battery.strings_in_parallel as f64,
        ),
    };
    plot::save(&fig, &plot::picture_path(csv, format))?;
    Ok(())
}

/// Draws the picture of every attack next to its `attack<N>_trace.csv` (if pictures are on).
pub fn plot_race(
    dir: &Path,
    sc: &Scenario,
    runs: &[LapRun],
    plots: PlotArgs,
) -> anyhow::Result<()> {
    for (a, r) in runs.iter().enumerate() {
        let which = format!("attack {} of {}", a + 1, runs.len());
        let csv = dir.join(format!("attack{}_trace.csv", a + 1));
        plot_lap(&csv, sc, r, lap_title(sc, &which, &r.summary), plots)?;
    }
    Ok(())
}

/// Draws `convergence.svg` (or `.png`) from the `convergence.csv` in `dir` (if pictures are on).
pub fn plot_convergence(
    dir: &Path,
    sc: &Scenario,
    objective: &str,
    plots: PlotArgs,
) -> anyhow::Result<()> {
    let Some(format) = plots.format() else {
        return Ok(());
    };
    let csv = dir.join("convergence.csv");
    let points = read_convergence_csv(&csv)?;
    let title = format!("{} — {objective}", sc.file.name);
    plot::convergence::plot_convergence(&title, &points, &plot::picture_path(&csv, format))?;
    Ok(())
}

/// An optional number as a CSV field: empty when there is none.
pub fn csv_field(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// Writes JSON (atomically).
pub fn json(dir: &Path, name: &str, v: &impl serde::Serialize) -> anyhow::Result<()> {
    write_json(&dir.join(name), v)?;
    Ok(())
}

/// Prints a race's outcome in a few lines.
pub fn print_race(title: &str, o: &RaceOutcome) {
    println!("{title}");
    for (i, a) in o.attacks.iter().enumerate() {
        println!(
            "  attack {}: {:>8} ({:>7.1} s)  {:6.2} Wh  SOC → {:.3}  max {:.2} A  heat {:.2}  {} shifts  {}",
            i + 1,
            evlap::report::format::mmss(a.lap_time_s),
            a.lap_time_s,
            a.energy_wh,
            a.soc_end,
            a.max_battery_current_a,
            a.max_breaker_heat,
            a.shifts,
            a.status.as_str()
        );
    }
    println!(
        "  race {} ({:.1} s), {:.1} Wh{}",
        evlap::report::format::mmss(o.total_time_s),
        o.total_time_s,
        o.energy_wh(),
        match &o.violation {
            None => String::from(", counts"),
            Some(v) => format!(" — does NOT count: {v}"),
        }
    );
}
