//! Whole-session cost (issue: rehab-sim) and logging overhead (issue: MCAP logs):
//! a 10 s session of the embedded default scenario with and without the MCAP log.
//! Run: `cargo bench --bench session`.
#![allow(missing_docs, clippy::unwrap_used)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use rehab::sim::scenario::{Scenario, DEFAULT_SCENARIO};
use rehab::sim::session;

fn scenario(duration: f64, substeps: usize) -> Scenario {
    scenario_from(DEFAULT_SCENARIO, duration, substeps, &[])
}

fn scenario_from(text: &str, duration: f64, substeps: usize, extra: &[&str]) -> Scenario {
    let mut sets = vec![
        format!("session.duration_s={duration}"),
        format!("session.substeps={substeps}"),
    ];
    sets.extend(extra.iter().map(|s| (*s).to_string()));
    let text = Scenario::apply_overrides(text, &sets, "bench").unwrap();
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
    // to a new file each time, as a run with its own log name writes: overwriting the last
    // iteration's 2.9 MB log made `File::create` truncate it first, which ext4 took 3-4 ms
    // for here (the filesystem's cost, not the log's; the next row measures it)
    let out = dir.join("rehab-bench.mcap");
    g.bench_function("mcap_log_1khz", |b| {
        b.iter_batched(
            || {
                let _ = std::fs::remove_file(&out);
            },
            |()| session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap(),
            BatchSize::PerIteration,
        )
    });
    g.bench_function("mcap_log_1khz_overwriting_the_last_log", |b| {
        b.iter(|| session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap())
    });
    // the compliant multibody orthosis (12 DOFs): the reference the rigid default is checked by
    let multibody = scenario_from(DEFAULT_SCENARIO, 10.0, 1, &["orthosis.model=\"multibody\""]);
    g.bench_function("no_log_multibody_orthosis", |b| {
        b.iter(|| session::run(&multibody, None, &stop, &mut |_| {}).unwrap())
    });
    // the model plant: rehab-core's own dynamics in place of Rapier, the same loop
    let model = scenario_from(DEFAULT_SCENARIO, 10.0, 1, &["session.plant=\"model\""]);
    g.bench_function("no_log_model_plant", |b| {
        b.iter(|| session::run(&model, None, &stop, &mut |_| {}).unwrap())
    });
    // the same, logged, with each compression (issue #27: the writer against the fastest
    // plant), and the default Rapier session with each, beside the unlogged rows above
    for comp in ["zstd", "lz4", "none"] {
        let set = format!("log.compression=\"{comp}\"");
        for (name, base) in [
            ("model_plant", vec!["session.plant=\"model\"", set.as_str()]),
            ("rapier", vec![set.as_str()]),
        ] {
            let sc = scenario_from(DEFAULT_SCENARIO, 10.0, 1, &base);
            let out = dir.join(format!("rehab-bench-{name}-{comp}.mcap"));
            g.bench_function(format!("mcap_log_{name}_{comp}"), |b| {
                b.iter_batched(
                    || {
                        let _ = std::fs::remove_file(&out);
                    },
                    |()| session::run(&sc, Some(out.clone()), &stop, &mut |_| {}).unwrap(),
                    BatchSize::PerIteration,
                )
            });
        }
    }
    let sc4 = scenario(10.0, 4);
    g.bench_function("no_log_4_substeps", |b| {
        b.iter(|| session::run(&sc4, None, &stop, &mut |_| {}).unwrap())
    });
    // how the cost grows: with a finer physics step, and with the articulated arm
    let fine = scenario(10.0, 1);
    let fine = scenario_from(
        &fine.to_toml(),
        10.0,
        1,
        &["session.dt_s=0.0005", "session.tau_s=0.002"],
    );
    g.bench_function("no_log_dt_0.5ms", |b| {
        b.iter(|| session::run(&fine, None, &stop, &mut |_| {}).unwrap())
    });
    let arm = scenario_from(
        include_str!("../scenarios/articulated_spastic_circle.toml"),
        10.0,
        1,
        &[],
    );
    g.bench_function("no_log_articulated_arm", |b| {
        b.iter(|| session::run(&arm, None, &stop, &mut |_| {}).unwrap())
    });
    g.finish();
    let mut g = c.benchmark_group("session_duration");
    g.sample_size(10);
    for d in [2.0, 20.0] {
        let sc = scenario(d, 1);
        g.bench_function(format!("no_log_{d}s"), |b| {
            b.iter(|| session::run(&sc, None, &stop, &mut |_| {}).unwrap())
        });
    }
    g.finish();
    // Rapier's own share: the world stepped 10 000 times under constant gravity torques,
    // nothing else: the default (rigid sensor, the handle stepped exactly: a 6-DOF multibody),
    // the compliant multibody orthosis (12 DOFs) and the bare arm
    let arm = rehab::sim::kinds::plant::arm_model().unwrap();
    let q0 = nalgebra::SVector::<f64, 6>::from([1.2, -1.6, 1.6, 0.0, 1.57, 0.0]);
    let mut d = rehab::core::robot::Data::new(&arm);
    let g0 = arm.gravity(&mut d, &q0);
    // with the orthosis attached, its weight held too (the supervisor's model: sensor and
    // handle carried by wrist 3), so that every world holds still as the bare arm does: a
    // falling arm would cost Rapier its energy guard (`dt·|q̇| ≥ 1e-3`) and compare unlike
    // with like
    let o = rehab::sim::plant::OrthosisParams::default();
    let carried = rehab::sim::kinds::plant::supervisor_model(&o).unwrap();
    let g_payload = carried.gravity(&mut d, &q0);
    let mut g = c.benchmark_group("rapier_only_10s");
    g.sample_size(10);
    // and the bare 6-DOF arm (the orthosis detached), the arm the Rapier figures are for
    use rehab::sim::plant::OrthosisModel::{Multibody, Rigid};
    for (name, substeps, attached, model) in [
        ("world_step_1_substep", 1, true, Rigid),
        ("world_step_4_substeps", 4, true, Rigid),
        ("multibody_orthosis_1_substep", 1, true, Multibody),
        ("multibody_orthosis_4_substeps", 4, true, Multibody),
        ("bare_arm_1_substep", 1, false, Rigid),
        ("bare_arm_4_substeps", 4, false, Rigid),
    ] {
        g.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let mut w = rehab::sim::plant::Ur5World::builder(&arm)
                        .orthosis(rehab::sim::plant::OrthosisParams {
                            attached,
                            model,
                            ..rehab::sim::plant::OrthosisParams::default()
                        })
                        .at(&q0)
                        .substeps(substeps)
                        .build()
                        .unwrap();
                    w.set_joint_torques(if attached { &g_payload } else { &g0 });
                    w
                },
                |mut w| {
                    for _ in 0..10_000 {
                        w.step();
                    }
                    w
                },
                criterion::BatchSize::PerIteration,
            );
        });
    }
    // the model plant alone, the same 10 000 steps: FD (CRBA, RNEA, Cholesky), the implicit
    // joint damping, the semi-implicit update, the exact handle and its Jacobians
    g.bench_function("model_plant_step", |b| {
        b.iter_batched(
            || {
                let o = rehab::sim::plant::OrthosisParams::default();
                let mut p = rehab::sim::plant::ModelPlant::new(&arm, o, &q0, 1e-3, 1, 0.0).unwrap();
                rehab::sim::plant::Plant::set_joint_torques(&mut p, &g_payload);
                p
            },
            |mut p| {
                for _ in 0..10_000 {
                    rehab::sim::plant::Plant::step(&mut p);
                }
                p
            },
            criterion::BatchSize::PerIteration,
        );
    });
    g.finish();
    let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    #[allow(clippy::cast_precision_loss)]
    let per_min = size as f64 * 6.0 / 1e6;
    println!("MCAP size: {size} bytes for 10 s simulated = {per_min:.1} MB per simulated minute");
}

/// The loop that ships (`engine::run`, issue #26: the bench measures it, not a copy), per
/// physics step: 1 s (1000 steps) of the default circle on the model plant, with the sensor,
/// the delay line, the law at every second step, the servo, the limiter, the supervisor and
/// the statistics observer; the plant's own share is `rapier_only_10s/model_plant_step`.
fn engine_run(c: &mut Criterion) {
    use rehab::sim::engine::{self, Observers};
    use rehab::sim::observe::SafetyStats;
    let sc = scenario_from(DEFAULT_SCENARIO, 1.0, 1, &["session.plant=\"model\""]);
    let mut g = c.benchmark_group("engine_run");
    g.throughput(criterion::Throughput::Elements(1000));
    g.bench_function("model_plant_1000_steps", |b| {
        b.iter_batched(
            || session::build(&sc).unwrap(),
            |mut s| {
                let mut stats = SafetyStats::default();
                let out = engine::run(&mut s, &mut Observers(vec![&mut stats])).unwrap();
                assert_eq!(out.steps, 1000);
                (s, stats)
            },
            BatchSize::PerIteration,
        );
    });
    g.finish();
}

/// Sweep throughput (issue #14): the default 10 s session, four seeds, on a rayon pool of one
/// thread and of two (`rehab_sim::sweep::run`, what `rehab-sim sweep --jobs` runs), with each
/// plant. Criterion reports sessions per second; per core-second is that over the threads.
fn sweep_throughput(c: &mut Criterion) {
    let axes = [rehab::sim::sweep::Axis::parse("session.seed=1,2,3,4").unwrap()];
    let mut g = c.benchmark_group("sweep_4_sessions");
    g.sample_size(10);
    g.throughput(criterion::Throughput::Elements(4));
    for plant in ["rapier", "model"] {
        let base = [format!("session.plant=\"{plant}\"")];
        for jobs in [1, 2] {
            g.bench_function(format!("{plant}_{jobs}_threads"), |b| {
                b.iter(|| {
                    let out = rehab::sim::sweep::run(DEFAULT_SCENARIO, "bench", &base, &axes, jobs)
                        .unwrap();
                    assert_eq!(out.len(), 4);
                    out
                });
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench, engine_run, sweep_throughput);
criterion_main!(benches);
