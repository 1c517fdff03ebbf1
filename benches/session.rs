//! Whole-session cost (issue: rehab-sim) and logging overhead (issue: MCAP logs):
//! a 10 s session of the embedded default scenario with and without the MCAP log.
//! Run: `cargo bench --bench session`.
#![allow(missing_docs, clippy::unwrap_used)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use rehab::sim::scenario::{Scenario, DEFAULT_SCENARIO};
use rehab::sim::session;

fn scenario(duration: f64, substeps: usize) -> Scenario {
    let text = Scenario::apply_overrides(
        DEFAULT_SCENARIO,
        &[
            format!("session.duration_s={duration}"),
            format!("session.substeps={substeps}"),
        ],
        "bench",
    )
    .unwrap();
    Scenario::from_toml(&text, "bench").unwrap()
}

fn bench(c: &mut Criterion) {
    let stop = Arc::new(AtomicBool::new(false));
    let dir = std::env::temp_dir();
    let mut g = c.benchmark_group("session_10s");
    g.sample_size(10);
    let sc = scenario(10.0, 1);
    g.bench_function("no_log", |b| {
        b.iter(|| session::run(&sc, None, &stop, &mut |_| {}).unwrap())
    });
    let out = dir.join("rehab-bench.mcap");
    g.bench_function("mcap_log_1khz", |b| {
        b.iter(|| session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap())
    });
    let sc4 = scenario(10.0, 4);
    g.bench_function("no_log_4_substeps", |b| {
        b.iter(|| session::run(&sc4, None, &stop, &mut |_| {}).unwrap())
    });
    g.finish();
    let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    #[allow(clippy::cast_precision_loss)]
    let per_min = size as f64 * 6.0 / 1e6;
    println!("MCAP size: {size} bytes for 10 s simulated = {per_min:.1} MB per simulated minute");
}

criterion_group!(benches, bench);
criterion_main!(benches);
