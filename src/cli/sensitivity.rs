//! `evlap sensitivity`: the seconds of race time each physical parameter is worth.

use std::path::PathBuf;

use anyhow::Context;
use evlap::io::Scenario;
use evlap::io::results::{CsvText, create_dir, default_out_dir, write_atomic};
use evlap::io::strategy_file::{load_strategy, strategy_toml};
use evlap::opt::objective::{Progress, RunLog};
use evlap::opt::pipeline::{Optimisation, Start, optimise};
use evlap::opt::search::SearchSettings;
use evlap::opt::sensitivity::{Derivative, Parameter, plan_fixed, race_reoptimised};
use evlap::plot::sensitivity::{SensitivityBar, plot_sensitivity};
use evlap::report::format::mmss;
use indicatif::{ProgressBar, ProgressStyle};

use super::common;

/// What each physical parameter is worth in race time: what a team should improve first.
///
/// For mass, C_d·A, C_rr, drivetrain (chain) efficiency, cell capacity, cell resistance, the
/// breaker's trip multiple and the cut-off voltage: the seconds of race time per unit and per 1 %,
/// by central differences at ±--step of the value, with the plan held fixed and (unless
/// --no-reoptimise) with the plan re-optimised at ±--reoptimise-step from it at a short budget
/// (--evals, the same seed at every point). Without --strategy, a plan is optimised first at
/// --plan-evals. Writes sensitivity.csv, a sorted bar chart and the plan into DIR.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// The plan (a strategy file from `evlap optimise`); default: optimised first.
    #[arg(long)]
    strategy: Option<PathBuf>,
    /// Relative step of the plan-fixed differences.
    #[arg(long, default_value_t = 0.02)]
    step: f64,
    /// Relative step of the re-optimised differences (larger: a short search is noisier than the
    /// simulator).
    #[arg(long, default_value_t = 0.05)]
    reoptimise_step: f64,
    /// Candidates of each re-optimisation (16 of them).
    #[arg(long, default_value_t = 3000)]
    evals: u64,
    /// Candidates of the plan's optimisation without --strategy.
    #[arg(long, default_value_t = 10_000)]
    plan_evals: u64,
    /// Measure with the plan held fixed only.
    #[arg(long)]
    no_reoptimise: bool,
    /// Seed of every search.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder (default: a new folder under results/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    plots: common::PlotArgs,
}

/// A progress bar over several searches: the position is the candidates of the searches done
/// plus those of the running one.
struct Searches {
    bar: ProgressBar,
    done: std::sync::atomic::AtomicU64,
}

impl Progress for Searches {
    fn update(&self, log: &RunLog) {
        let done = self.done.load(std::sync::atomic::Ordering::Relaxed);
        self.bar.set_position(done + log.evaluations);
    }
}

impl Searches {
    fn new(len: u64, what: &str) -> Self {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg} (left {eta})",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        Self {
            bar,
            done: Default::default(),
        }
    }

    fn next(&self, evaluations: u64) {
        self.done
            .fetch_add(evaluations, std::sync::atomic::Ordering::Relaxed);
    }
}

/// The words of a derivative: the direction of the parameter that speeds the car, and the
/// seconds it gains per unit and per 1 % in that direction (negative).
fn gain(p: Parameter, d: &Derivative) -> (&'static str, f64, f64) {
    let (less, more) = p.words();
    if d.per_unit_s > 0.0 {
        (less, -d.per_unit_s, -d.per_percent_s)
    } else {
        (more, d.per_unit_s, d.per_percent_s)
    }
}

pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.step > 0.0 && a.step < 0.5,
        "--step must be in (0, 0.5), got {}",
        a.step
    );
    anyhow::ensure!(
        a.reoptimise_step > 0.0 && a.reoptimise_step < 0.5,
        "--reoptimise-step must be in (0, 0.5), got {}",
        a.reoptimise_step
    );
    anyhow::ensure!(a.evals >= 100, "--evals must be at least 100");
    let sc = Scenario::load(&a.scenario)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir("sensitivity", &sc.file.name));
    create_dir(&out)?;
    let rules = sc.race;
    let space = common::default_space(
        &sc,
        rules.attacks,
        common::DEFAULT_TARGET_KNOTS,
        common::DEFAULT_CAP_KNOTS,
        common::PER_GEAR_SHIFT,
    );
    let gears = sc.car.drivetrain.gears();
    let plan = match &a.strategy {
        Some(p) => load_strategy(p, gears, sc.track.length_m, rules.attacks)?,
        None => {
            let bar = Searches::new(a.plan_evals, "optimising the plan");
            let settings = SearchSettings::evaluations(a.seed, a.plan_evals);
            let found = optimise(
                &common::race_problem(&sc, rules, space.clone(), &bar),
                &sc.strategy.shift,
                &settings,
                Start::default(),
            )?;
            bar.bar.finish_and_clear();
            match found {
                Optimisation::Optimised(o) => o.strategy,
                Optimisation::NoBaseline(b) => anyhow::bail!(
                    "no plan counts for {}: the closest constant target ({:.1} km/h) fails because {}",
                    sc.file.name,
                    b.target_mps * 3.6,
                    b.outcome.violation.map_or("—".into(), |v| v.to_string())
                ),
            }
        }
    };
    write_atomic(
        &out.join("plan.toml"),
        strategy_toml(
            &plan,
            &format!("the plan of evlap sensitivity on {}", sc.file.name),
        )
        .as_bytes(),
    )?;
    let attacks = plan.attack_strategies();
    let nominal = evlap::opt::sensitivity::race_fixed(&sc.car, &sc.track, sc.sim, &attacks, &rules);
    let params = Parameter::ALL;
    let fixed = plan_fixed(
        &sc.car, &sc.track, sc.sim, &attacks, &rules, &params, a.step,
    );

    let reopt: Option<Vec<Derivative>> = if a.no_reoptimise {
        None
    } else {
        let bar = Searches::new(
            a.evals * 2 * params.len() as u64,
            "re-optimising at ± each parameter",
        );
        let settings = SearchSettings::evaluations(a.seed, a.evals);
        let mut v = Vec::new();
        for &p in &params {
            let at = |r: f64| -> anyhow::Result<_> {
                let car = p.scaled(&sc.car, r);
                let pt = race_reoptimised(
                    &car, &sc.track, sc.sim, &rules, &space, &plan, &settings, &bar,
                )
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("re-optimising at {} {:+}%", p.name(), 100.0 * r))?;
                bar.next(a.evals);
                Ok(pt)
            };
            let (m, pl) = (at(-a.reoptimise_step)?, at(a.reoptimise_step)?);
            v.push(Derivative::central(
                p,
                p.value(&sc.car),
                a.reoptimise_step,
                m,
                pl,
            ));
        }
        bar.bar.finish_and_clear();
        Some(v)
    };

    // CSV, in the parameters' order.
    let mut csv = CsvText::new([
        "parameter",
        "value",
        "unit",
        "fixed_step",
        "fixed_minus_s",
        "fixed_plus_s",
        "fixed_counts",
        "fixed_per_unit_s",
        "fixed_per_percent_s",
        "reoptimised_step",
        "reoptimised_minus_s",
        "reoptimised_plus_s",
        "reoptimised_counts",
        "reoptimised_per_unit_s",
        "reoptimised_per_percent_s",
    ])?;
    for (i, &p) in params.iter().enumerate() {
        let f = &fixed[i];
        let r = reopt.as_ref().map(|v| v[i]);
        let opt = |g: fn(&Derivative) -> String| r.as_ref().map_or(String::new(), g);
        csv.row([
            p.name().to_string(),
            p.value(&sc.car).to_string(),
            p.unit().1.to_string(),
            a.step.to_string(),
            f.minus.time_s.to_string(),
            f.plus.time_s.to_string(),
            f.counts().to_string(),
            f.per_unit_s.to_string(),
            f.per_percent_s.to_string(),
            if r.is_some() {
                a.reoptimise_step.to_string()
            } else {
                String::new()
            },
            opt(|d| d.minus.time_s.to_string()),
            opt(|d| d.plus.time_s.to_string()),
            opt(|d| d.counts().to_string()),
            opt(|d| d.per_unit_s.to_string()),
            opt(|d| d.per_percent_s.to_string()),
        ])?;
    }
    write_atomic(&out.join("sensitivity.csv"), csv.finish()?.as_bytes())?;

    // Sorted by the size of the plan-fixed gain per 1 %.
    let mut order: Vec<usize> = (0..params.len()).collect();
    order.sort_by(|&i, &j| {
        fixed[j]
            .per_percent_s
            .abs()
            .total_cmp(&fixed[i].per_percent_s.abs())
    });
    println!(
        "{} — sensitivity of the race time ({}, plan as driven: {}{})",
        sc.file.name,
        a.strategy
            .as_ref()
            .map_or("plan optimised here".to_string(), |p| p
                .display()
                .to_string()),
        mmss(nominal.time_s),
        if nominal.counts {
            ""
        } else {
            ", does not count"
        }
    );
    println!(
        "  central differences: plan fixed at ±{:.1} %{}",
        100.0 * a.step,
        if reopt.is_some() {
            format!(
                ", plan re-optimised at ±{:.1} % ({} candidates each, seed {})",
                100.0 * a.reoptimise_step,
                a.evals,
                a.seed
            )
        } else {
            String::new()
        }
    );
    println!(
        "  {:<36} {:>10} {:>11} {:>11} {:>13} {:>13}",
        "parameter (direction that gains)",
        "value",
        "fixed /unit",
        "fixed /1 %",
        "re-opt /unit",
        "re-opt /1 %"
    );
    let mut bars = Vec::new();
    for &i in &order {
        let p = params[i];
        let (dir, per_unit, per_pct) = gain(p, &fixed[i]);
        let sign = if fixed[i].per_unit_s > 0.0 { -1.0 } else { 1.0 };
        let re = reopt.as_ref().map(|v| v[i]);
        let label = format!("{} {dir}: {:+.2} s", p.unit().1, per_unit);
        println!(
            "  {:<36} {:>10.4} {:>9.2} s {:>9.2} s {:>13} {:>13}{}",
            format!("{} {dir}", p.unit().1),
            p.value(&sc.car),
            per_unit,
            per_pct,
            re.map_or("—".into(), |d| format!("{:.2} s", sign * d.per_unit_s)),
            re.map_or("—".into(), |d| format!("{:.2} s", sign * d.per_percent_s)),
            if fixed[i].counts() && re.is_none_or(|d| d.counts()) {
                ""
            } else {
                "  (a perturbed race does not count)"
            }
        );
        bars.push(SensitivityBar {
            label,
            fixed_s: per_pct,
            reoptimised_s: re.map(|d| sign * d.per_percent_s),
        });
    }
    if let Some(fmt) = a.plots.format() {
        let path = evlap::plot::picture_path(&out.join("sensitivity.csv"), fmt);
        plot_sensitivity(
            &format!(
                "{}: race time bought by a 1 % better value (per unit in the labels)",
                sc.file.name
            ),
            &bars,
            &path,
        )?;
    }
    println!("wrote {}", out.display());
    Ok(())
}
