//! Criterion benchmarks of one attack's dynamic programme on `scenarios/kv40-race.toml` at the
//! default grid (2 m stages, 0.1 m/s, 20 levels, the controller's 5 A cap, standing start from
//! SOC 1): one pass (backward and forward, `max_iterations = 1`) with free shifts and with the
//! scenario's shift rules, on 1 and 2 rayon threads. A full solve is two passes (free) or three
//! (rules): multiply. docs/dp.md has the figures.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use evlap::io::Scenario;
use evlap::opt::dp::{DpSettings, ShiftRules, solve_lap, solve_lap_with_rules};
use std::hint::black_box;

fn dp(c: &mut Criterion) {
    let sc = Scenario::load(std::path::Path::new("scenarios/kv40-race.toml")).expect("loads");
    let mut s = DpSettings::new(&sc.car, 1.0, sc.sim.dt_s);
    s.max_iterations = 1;
    let rules = ShiftRules::from_timing(&sc.car.shift_timing);
    let mut g = c.benchmark_group("dp one pass, default grid");
    g.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        g.bench_with_input(BenchmarkId::new("free", threads), &threads, |b, _| {
            b.iter(|| pool.install(|| black_box(solve_lap(&sc.car, &sc.track, &s).unwrap())))
        });
        g.bench_with_input(BenchmarkId::new("rules", threads), &threads, |b, _| {
            b.iter(|| {
                pool.install(|| {
                    black_box(solve_lap_with_rules(&sc.car, &sc.track, &s, &rules).unwrap())
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, dp);
criterion_main!(benches);
