//! Criterion benchmarks of the simulators on `scenarios/kv40-race.toml` at dt = 0.05 s: one step,
//! one scalar lap (with and without its trace), and batches of 1, 64, 1024 and 16384 candidates
//! (a random search population: 24 target knots, 12 current-cap knots, per-gear thresholds), and
//! 1024 candidates on one thread on each instruction set of the batch kernel this CPU has.
//! `evlap bench` prints the same throughput as candidate-steps per second.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use evlap::io::Scenario;
use evlap::opt::sample::{Spread, sample_strategies};
use evlap::sim::batch::{Isa, ParamBatch, StateBatch, run_batch, run_batch_on};
use evlap::sim::{Lane, LaneState, LapStatus, lap_summary, run_lap, step};
use rand::SeedableRng;
use std::hint::black_box;

fn scenario() -> Scenario {
    Scenario::load(std::path::Path::new("scenarios/kv40-race.toml")).expect("scenario loads")
}

fn scalar(c: &mut Criterion) {
    let sc = scenario();
    let k = sc.kernel();
    let lane = Lane::new(&sc.car, &sc.car.params);
    // One step from mid-lap states (the first 2000 steps of a lap, replayed).
    let mut states = Vec::new();
    let mut st = LaneState::start(&sc.car, &sc.strategy, &sc.start);
    while states.len() < 2000 && st.status == LapStatus::Running {
        states.push(st);
        step(&sc.car, &sc.track, &k, &lane, &sc.strategy, &mut st);
    }
    let mut g = c.benchmark_group("step");
    g.throughput(Throughput::Elements(states.len() as u64));
    g.bench_function("one step (x2000 states)", |b| {
        b.iter(|| {
            for s in &states {
                let mut s = *s;
                black_box(step(&sc.car, &sc.track, &k, &lane, &sc.strategy, &mut s));
            }
        })
    });
    g.finish();
    let mut g = c.benchmark_group("scalar lap");
    g.bench_function("summary only", |b| {
        b.iter(|| {
            lap_summary(
                &sc.car,
                &sc.track,
                &k,
                &sc.car.params,
                &sc.strategy,
                &sc.start,
            )
            .0
        })
    });
    g.bench_function("with trace", |b| {
        b.iter(|| {
            run_lap(
                &sc.car,
                &sc.track,
                &k,
                &sc.car.params,
                &sc.strategy,
                &sc.start,
            )
            .summary
        })
    });
    g.finish();
}

fn batch(c: &mut Criterion) {
    let sc = scenario();
    let k = sc.kernel();
    let mut g = c.benchmark_group("batch");
    for &n in &[1usize, 64, 1024, 16384] {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let strategies =
            sample_strategies(8, sc.track.length_m, n, 24, 12, Spread::SEARCH, &mut rng);
        let params = ParamBatch::uniform(&sc.car.params, n);
        // Steps in one run, for the throughput figure.
        let mut probe = StateBatch::start(&sc.car, &strategies, |_| sc.start);
        let steps = run_batch(&sc.car, &sc.track, &k, &strategies, &params, &mut probe);
        g.throughput(Throughput::Elements(steps));
        if n >= 1024 {
            g.sample_size(10);
        }
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                let mut state = StateBatch::start(&sc.car, &strategies, |_| sc.start);
                run_batch(&sc.car, &sc.track, &k, &strategies, &params, &mut state)
            })
        });
    }
    g.finish();
}

/// The batch kernel on each instruction set, one thread, the same population.
fn by_isa(c: &mut Criterion) {
    let sc = scenario();
    let k = sc.kernel();
    let n = 1024;
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let strategies = sample_strategies(8, sc.track.length_m, n, 24, 12, Spread::SEARCH, &mut rng);
    let params = ParamBatch::uniform(&sc.car.params, n);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    let mut g = c.benchmark_group("batch by isa (1024 lanes, 1 thread)");
    g.sample_size(10);
    let run = |isa, state: &mut StateBatch| {
        run_batch_on(isa, &sc.car, &sc.track, &k, &strategies, &params, state)
    };
    for isa in Isa::all_available() {
        let mut probe = StateBatch::start(&sc.car, &strategies, |_| sc.start);
        g.throughput(Throughput::Elements(run(isa, &mut probe)));
        g.bench_function(isa.as_str(), |b| {
            b.iter(|| {
                pool.install(|| {
                    let mut state = StateBatch::start(&sc.car, &strategies, |_| sc.start);
                    run(isa, &mut state)
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, scalar, batch, by_isa);
criterion_main!(benches);
