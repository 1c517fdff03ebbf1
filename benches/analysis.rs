//! Benchmarks of the stability analysis (issue: workspace and stability analysis).
//! Run: `cargo bench --bench analysis`.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rehab::core::analysis::chart::{Axis, Method, Param, TeachingInChart};
use rehab::core::analysis::plants::{human_machine_chain, ChainParams};
use rehab::core::analysis::sampled::{ControlLaw, SampledLoop};
use rehab::core::analysis::teaching_in::dominant_modulus_row_gamma;
use rehab::core::analysis::TeachingIn;

fn spec() -> TeachingInChart {
    TeachingInChart {
        base: TeachingIn::case_study(false),
        kp_s_per_kg: 0.01,
        delay_samples: 1,
        ms_kg: 0.0,
    }
}

fn bench(c: &mut Criterion) {
    let ti = TeachingIn::case_study(false);
    c.bench_function("multipliers/closed_form_one_point", |b| {
        b.iter(|| black_box(&ti).multipliers(black_box(0.01)));
    });
    c.bench_function("multipliers/map_eigenvalues_one_point", |b| {
        b.iter(|| black_box(&ti).map_eigenvalues(black_box(0.01)));
    });
    let x = Axis::new(Param::Gamma, 0.01, 2.5, 1000).unwrap();
    let y = Axis::new(Param::P, -2.5, 3.0, 1000).unwrap();
    let mut g = c.benchmark_group("chart_1000x1000");
    g.sample_size(10);
    g.bench_function("closed_form", |b| {
        b.iter(|| spec().compute(x, y, Method::ClosedForm).unwrap());
    });
    // one core: the per-cell cost of the closed-form kernel (issue target ≤ 3 ns per cell)
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    g.bench_function("closed_form_one_thread", |b| {
        b.iter(|| one.install(|| spec().compute(x, y, Method::ClosedForm).unwrap()));
    });
    // the kernel alone, one core, into a buffer already touched: what a cell costs without
    // the fresh 8 MB result's page faults (b1, 1 − cos γ and sin γ precomputed per γ, as the
    // chart does)
    let gammas = x.values();
    let b1: Vec<f64> = gammas.iter().map(|g| 1.0 - 2.0 * g.cos()).collect();
    let omc: Vec<f64> = gammas.iter().map(|g| 1.0 - g.cos()).collect();
    let sin: Vec<f64> = gammas.iter().map(|g| g.sin()).collect();
    let ps = y.values();
    let mut buf = vec![1.0; 1_000_000];
    g.bench_function("kernel_only_one_thread", |b| {
        b.iter(|| {
            for (row, &p) in buf.chunks_mut(1000).zip(&ps) {
                dominant_modulus_row_gamma(&b1, &omc, &sin, p, row);
            }
            black_box(&buf);
        });
    });
    let chart = spec().compute(x, y, Method::ClosedForm).unwrap();
    g.bench_function("csv_to_memory", |b| {
        b.iter(|| {
            let mut out = Vec::with_capacity(48_000_000);
            chart.write_csv(&mut out).unwrap();
            out
        });
    });
    let dir = std::env::temp_dir().join(format!("rehab-bench-npy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    g.bench_function("npy_file", |b| {
        b.iter(|| {
            rehab::sim::npy::write_f64(&dir.join("rho.npy"), &[1000, 1000], &chart.spectral_radius)
                .unwrap();
        });
    });
    g.bench_function("map_eigenvalues_rayon", |b| {
        b.iter(|| spec().compute(x, y, Method::MapEigenvalues).unwrap());
    });
    g.finish();
    let p = ChainParams::default();
    c.bench_function("general_map/3dof_chain_build", |b| {
        b.iter(|| {
            SampledLoop::new(
                human_machine_chain(black_box(&p)).unwrap(),
                &ControlLaw::KovacsStepan { kp_s_per_kg: 0.01 },
                0.03,
                1,
            )
            .unwrap()
            .map()
            .unwrap()
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
