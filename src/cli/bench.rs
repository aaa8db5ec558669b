//! `evlap bench`: throughput of the scalar and batch simulators.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use evlap::io::Scenario;
use evlap::opt::sample::{Spread, sample_strategies};
use evlap::sim::batch::{Isa, ParamBatch, StateBatch, StrategyBatch, bytes_per_lane, run_batch_on};
use evlap::sim::lap_summary;
use rand::SeedableRng;
use serde::Serialize;

/// Measure simulator throughput: candidate-steps per second and laps per second.
///
/// Runs a random population of strategies (24 target-speed knots, 12 current-cap knots,
/// per-gear thresholds) on the scenario: the scalar simulator lap by lap on one thread, the batch
/// simulator on one thread and on all threads, and a "mixed" batch whose laps last from ~8 to
/// ~20 minutes. Each figure is the median of --repeats runs measured in this one process.
///
/// The batch runs on the best SIMD instruction set of this CPU (AVX-512: 8 lanes, AVX2: 4, else
/// the scalar step lane by lane); --isa forces one, and --compare-isas measures the batch on one
/// thread on every instruction set this CPU has, side by side in the same run.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML).
    #[arg(default_value = "scenarios/kv40-race.toml")]
    scenario: PathBuf,
    /// Candidates in the batch.
    #[arg(long, default_value_t = 4096, value_parser = super::common::whole_in::<1, 10_000_000>)]
    candidates: usize,
    /// Threads for the parallel batch (default: all cores).
    #[arg(long, value_parser = super::common::whole_in::<1, 4096>)]
    threads: Option<usize>,
    /// Runs of each measurement; the median is reported.
    #[arg(long, default_value_t = 3, value_parser = super::common::whole_in::<1, 1000>)]
    repeats: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Measure only the batch on all threads (quick with a million candidates: a memory check).
    #[arg(long)]
    batch_only: bool,
    /// Instruction set of the batch kernel (default: the best this CPU has).
    #[arg(long, value_enum)]
    isa: Option<IsaArg>,
    /// Also measure the batch on one thread on every instruction set this CPU has.
    #[arg(long)]
    compare_isas: bool,
}

/// An instruction set on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum IsaArg {
    /// One lane at a time (the scalar step).
    Scalar,
    /// AVX2 + FMA: 4 lanes.
    Avx2,
    /// AVX-512: 8 lanes.
    Avx512,
}

impl From<IsaArg> for Isa {
    fn from(a: IsaArg) -> Isa {
        match a {
            IsaArg::Scalar => Isa::Scalar,
            IsaArg::Avx2 => Isa::Avx2,
            IsaArg::Avx512 => Isa::Avx512,
        }
    }
}

#[derive(Debug, Serialize)]
struct Report {
    scenario: String,
    candidates: usize,
    threads: usize,
    repeats: usize,
    /// Instruction set of the batch kernel.
    isa: Isa,
    /// f64 lanes per instruction of that instruction set.
    simd_lanes: usize,
    dt_s: f64,
    steps_per_lap: f64,
    scalar_steps_per_s: Option<f64>,
    batch_steps_per_s_1t: Option<f64>,
    batch_steps_per_s: f64,
    batch_steps_per_s_per_core: f64,
    thread_scaling: Option<f64>,
    mixed_steps_per_s: Option<f64>,
    mixed_to_uniform_ratio: Option<f64>,
    laps_per_s: f64,
    laps_per_s_1t: Option<f64>,
    scalar_laps_per_s: Option<f64>,
    bytes_per_lane: usize,
    bytes_for_1m_lanes: usize,
    /// Candidate × sampled-car lanes of a robust search (the scenario's [uncertainty]).
    robust_steps_per_s: Option<f64>,
    robust_to_batch_ratio: Option<f64>,
    /// With --compare-isas: the batch on one thread on each instruction set, steps/s.
    batch_steps_per_s_1t_by_isa: Option<std::collections::BTreeMap<&'static str, f64>>,
    peak_rss_bytes: Option<u64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// (steps, seconds) of one batch run.
fn time_batch(
    isa: Isa,
    sc: &Scenario,
    strategies: &StrategyBatch,
    params: &ParamBatch,
) -> (u64, f64) {
    let mut state = StateBatch::start(&sc.car, strategies, |_| sc.start);
    let t0 = Instant::now();
    let steps = run_batch_on(
        isa,
        &sc.car,
        &sc.track,
        &sc.kernel(),
        strategies,
        params,
        &mut state,
    );
    (steps, t0.elapsed().as_secs_f64())
}

fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(a.candidates > 0, "--candidates must be at least 1");
    anyhow::ensure!(a.repeats > 0, "--repeats must be at least 1");
    let sc = Scenario::load(&a.scenario)?;
    let isa = a.isa.map_or_else(Isa::best, Isa::from);
    anyhow::ensure!(
        isa.available(),
        "--isa {}: this CPU does not have it (it has {})",
        isa.as_str(),
        Isa::all_available()
            .iter()
            .map(|i| i.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(threads > 0, "--threads must be at least 1");
    let gears = sc.car.drivetrain.gears();
    let lap = sc.track.length_m;
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let strategies = sample_strategies(gears, lap, a.candidates, 24, 12, Spread::SEARCH, &mut rng);
    // The mixed population is only built when it is measured (it would double the memory).
    let mixed = if a.batch_only {
        sample_strategies(gears, lap, 1, 24, 12, Spread::MIXED, &mut rng)
    } else {
        sample_strategies(gears, lap, a.candidates, 24, 12, Spread::MIXED, &mut rng)
    };
    let params = ParamBatch::uniform(&sc.car.params, a.candidates);
    let pool1 = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("thread pool")?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("thread pool")?;
    let note = |s: &str| {
        if !a.json {
            eprintln!("  {s}");
        }
    };

    // Scalar: the owned strategies lap by lap on this thread (at most 512 of them).
    let n_scalar = a.candidates.min(512);
    let owned: Vec<_> = if a.batch_only {
        Vec::new()
    } else {
        (0..n_scalar).map(|i| strategies.to_strategy(i)).collect()
    };
    let kernel = sc.kernel();
    let mut scalar = Vec::new();
    for _ in 0..a.repeats {
        if a.batch_only {
            break;
        }
        note("scalar …");
        let t0 = Instant::now();
        let mut steps = 0u64;
        for s in &owned {
            let (_, st) = lap_summary(&sc.car, &sc.track, &kernel, &sc.car.params, s, &sc.start);
            // every step covers dt but the last, which ends at the line
            steps += (st.time_s / sc.sim.dt_s).ceil() as u64;
        }
        scalar.push(steps as f64 / t0.elapsed().as_secs_f64());
    }
    let robust_lanes = super::robust::bench_lanes(&sc, a.candidates, &mut rng);
    let (mut one, mut all, mut mix, mut rob) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut steps_per_lap = 0.0;
    for _ in 0..a.repeats {
        if !a.batch_only {
            note("batch, 1 thread …");
            let (s, t) = pool1.install(|| time_batch(isa, &sc, &strategies, &params));
            one.push(s as f64 / t);
        }
        note(&format!("batch, {threads} threads …"));
        let (s, t) = pool.install(|| time_batch(isa, &sc, &strategies, &params));
        steps_per_lap = s as f64 / a.candidates as f64;
        all.push(s as f64 / t);
        if let Some((strategies, params, starts)) = &robust_lanes {
            note(&format!("robust lanes, {threads} threads …"));
            let (s, t) = pool.install(|| {
                let mut state = StateBatch::start(&sc.car, strategies, |i| starts[i]);
                let t0 = Instant::now();
                let s = run_batch_on(
                    isa, &sc.car, &sc.track, &kernel, strategies, params, &mut state,
                );
                (s, t0.elapsed().as_secs_f64())
            });
            rob.push(s as f64 / t);
        }
        if !a.batch_only {
            note(&format!("mixed batch, {threads} threads …"));
            let (s, t) = pool.install(|| time_batch(isa, &sc, &mixed, &params));
            mix.push(s as f64 / t);
        }
    }
    // Every instruction set on one thread, side by side, the repeats interleaved.
    let by_isa = a.compare_isas.then(|| {
        let isas = Isa::all_available();
        let mut rates = vec![Vec::new(); isas.len()];
        for _ in 0..a.repeats {
            for (k, &i) in isas.iter().enumerate() {
                note(&format!("batch on {}, 1 thread …", i.as_str()));
                let (s, t) = pool1.install(|| time_batch(i, &sc, &strategies, &params));
                rates[k].push(s as f64 / t);
            }
        }
        isas.iter()
            .zip(rates)
            .map(|(i, r)| (i.as_str(), median(r)))
            .collect::<std::collections::BTreeMap<_, _>>()
    });
    let med = |v: Vec<f64>| (!v.is_empty()).then(|| median(v));
    let (scalar, one, mix, rob) = (med(scalar), med(one), med(mix), med(rob));
    let all = median(all);
    let bpl = bytes_per_lane(&strategies);
    let r = Report {
        scenario: sc.file.name.clone(),
        candidates: a.candidates,
        threads,
        repeats: a.repeats,
        isa,
        simd_lanes: isa.lanes(),
        dt_s: sc.sim.dt_s,
        steps_per_lap,
        scalar_steps_per_s: scalar,
        batch_steps_per_s_1t: one,
        batch_steps_per_s: all,
        batch_steps_per_s_per_core: all / threads as f64,
        thread_scaling: one.map(|o| all / o),
        mixed_steps_per_s: mix,
        mixed_to_uniform_ratio: mix.map(|m| m / all),
        laps_per_s: all / steps_per_lap,
        laps_per_s_1t: one.map(|o| o / steps_per_lap),
        scalar_laps_per_s: scalar.map(|s| s / steps_per_lap),
        bytes_per_lane: bpl,
        bytes_for_1m_lanes: bpl * 1_000_000,
        robust_steps_per_s: rob,
        robust_to_batch_ratio: rob.map(|r| r / all),
        batch_steps_per_s_1t_by_isa: by_isa,
        peak_rss_bytes: peak_rss_bytes(),
    };
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    println!(
        "{} — {} candidates, dt {} s, {:.0} steps per lap, median of {} runs; batch on {} ({} lanes)",
        r.scenario,
        r.candidates,
        r.dt_s,
        r.steps_per_lap,
        r.repeats,
        r.isa.as_str(),
        r.simd_lanes
    );
    let fmt = |v: Option<f64>, prec: usize| v.map_or("—".to_string(), |x| format!("{x:.prec$e}"));
    let fmt1 = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.1}"));
    println!("  path                       candidate-steps/s     laps/s");
    println!(
        "  scalar, 1 thread          {:>14}  {:>10}",
        fmt(r.scalar_steps_per_s, 3),
        fmt1(r.scalar_laps_per_s)
    );
    println!(
        "  batch, 1 thread           {:>14}  {:>10}",
        fmt(r.batch_steps_per_s_1t, 3),
        fmt1(r.laps_per_s_1t)
    );
    println!(
        "  batch, {:>2} threads         {:>14.3e}  {:>10.1}",
        threads, r.batch_steps_per_s, r.laps_per_s
    );
    println!(
        "  mixed-length batch        {:>14}  ({} of the uniform batch)",
        fmt(r.mixed_steps_per_s, 3),
        r.mixed_to_uniform_ratio
            .map_or("—".into(), |x| format!("{:.0} %", 100.0 * x))
    );
    println!(
        "  robust lanes (16 cars each) {:>12}  ({} of the batch)",
        fmt(r.robust_steps_per_s, 3),
        r.robust_to_batch_ratio
            .map_or("—".into(), |x| format!("{:.0} %", 100.0 * x))
    );
    println!(
        "  scaling 1 → {} threads: {}; {:.3e} steps/s per core",
        threads,
        r.thread_scaling.map_or("—".into(), |x| format!("{x:.2}×")),
        r.batch_steps_per_s_per_core
    );
    for (name, rate) in r.batch_steps_per_s_1t_by_isa.iter().flatten() {
        println!("  batch on {name:<8}, 1 thread {rate:>12.3e}");
    }
    println!(
        "  memory: {} bytes per lane ({:.0} MiB for a million lanes); peak RSS {}",
        r.bytes_per_lane,
        r.bytes_for_1m_lanes as f64 / (1 << 20) as f64,
        r.peak_rss_bytes.map_or("n/a".into(), |b| format!(
            "{:.0} MiB",
            b as f64 / (1 << 20) as f64
        ))
    );
    Ok(())
}
