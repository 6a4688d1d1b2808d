//! Criterion benches of the offline core: one FARC step, how it scales with the number of
//! joints and of fuzzy rules, one plant step (ground and free-floating), one PD step, and
//! the whole 10 s paper scenario (what its output costs is `farc_tools`' `output` bench).
//! Figures and their reading: `BENCHMARKS.md`.
//!
//! `cargo bench -p closed_loop --bench offline_core` (all groups, one run, so the ratios
//! between groups come from the same machine state); a group alone with a filter, e.g.
//! `cargo bench -p closed_loop --bench offline_core -- plant_step`.
//!
//! Stateful routines (the law adapts, the plant moves) are timed with `iter_custom`: each
//! sample starts from the same warmed-up object (cloned outside the timed loop), so the
//! state never drifts over the millions of iterations criterion runs.

use std::hint::black_box;
use std::time::{Duration, Instant};

mod common;

use closed_loop::cases::Named;
use closed_loop::runner::{ControllerSpec, Scenario, Schedule, run_with};
use common::{DT, WarmLaw, farc_with_sets, moving_plant, warm_law};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use farc_controller::{
    FarcParams, PdController, PdParams, RefSample, Trajectory, TrajectoryConfig,
};
use plant_sim::Mode;

/// Time `iters` FARC steps from a fresh copy of the warmed-up law.
fn time_farc(warm: &WarmLaw, iters: u64) -> Duration {
    let mut w = warm.clone();
    let mut failed = 0u64;
    let start = Instant::now();
    for _ in 0..iters {
        let ok = w
            .law
            .step(
                black_box(&w.q),
                black_box(&w.qd),
                black_box(&w.reference),
                DT,
            )
            .map(|t| black_box(t.tau[0]))
            .is_ok();
        failed += u64::from(!ok);
    }
    let elapsed = start.elapsed();
    assert_eq!(failed, 0, "FARC step failed during the bench");
    elapsed
}

fn farc_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("farc_step");
    for (name, params) in [
        ("default_n2_81rules", FarcParams::paper(2)),
        ("as_printed_n2_81rules", FarcParams::paper_as_printed(2)),
        ("learning_n2_225_25rules", FarcParams::learning(2)),
        ("learning_n2_with_identifier", {
            let mut p = FarcParams::learning(2);
            p.composite.as_mut().expect("composite").identifier =
                Some(farc_controller::law::learning_identifier());
            p
        }),
    ] {
        let warm = warm_law(params);
        g.bench_function(name, |b| b.iter_custom(|iters| time_farc(&warm, iters)));
    }
    g.finish();
}

fn farc_scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("farc_scaling");
    for n in [2usize, 3] {
        let params = FarcParams::paper(n);
        let rules = params.fuzzy_u.rules();
        let warm = warm_law(params);
        g.bench_function(
            BenchmarkId::new("joints", format!("n{n}_{rules}rules")),
            |b| b.iter_custom(|iters| time_farc(&warm, iters)),
        );
    }
    for k in [2usize, 3, 4, 5] {
        let params = farc_with_sets(k);
        let rules = params.fuzzy_u.rules();
        let warm = warm_law(params);
        g.bench_function(
            BenchmarkId::new("sets_per_input_n2", format!("{k}sets_{rules}rules")),
            |b| b.iter_custom(|iters| time_farc(&warm, iters)),
        );
    }
    g.finish();
}

/// Per-period work the runner does besides the law and the plant: the reference sample and
/// `AdaptiveState::max_abs` (the row's `adaptive_max`, over all 6 x 81 estimates for n = 2).
fn runner_overhead(c: &mut Criterion) {
    let mut g = c.benchmark_group("runner_overhead");
    let warm = warm_law(FarcParams::paper(2));
    g.bench_function("adaptive_max_abs_n2_81rules", |b| {
        b.iter(|| black_box(black_box(&warm.law).state().max_abs()))
    });
    let traj = TrajectoryConfig::default();
    let mut r = RefSample::zeros(2);
    let mut t = 0.0;
    g.bench_function("circle_sample", |b| {
        b.iter(|| {
            t += DT;
            traj.sample(black_box(t), &mut r);
            black_box(r.qdd[1])
        })
    });
    g.finish();
}

fn pd_step(c: &mut Criterion) {
    let mut pd = PdController::new(PdParams::paper()).expect("valid PD parameters");
    let traj = TrajectoryConfig::default();
    let mut r = RefSample::zeros(2);
    traj.sample(0.1, &mut r);
    let q: Vec<f64> = r.q.iter().map(|v| v + 0.01).collect();
    let qd: Vec<f64> = r.qd.iter().map(|v| v - 0.02).collect();
    c.bench_function("pd_step/paper_n2", |b| {
        b.iter(|| {
            let t = pd
                .step(black_box(&q), black_box(&qd), black_box(&r))
                .expect("PD step");
            black_box(t.tau[0])
        })
    });
}

fn plant_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("plant_step");
    for n in [2usize, 3] {
        for mode in [Mode::Ground, Mode::Space] {
            let plant = moving_plant(n, mode);
            // Zero torque keeps the motion bounded (a swinging double/triple pendulum on
            // the ground, constant momenta in orbit); the cost of a step does not depend on
            // the torque's value. The state is restored before each sample.
            let tau = vec![0.0; n];
            g.bench_function(
                BenchmarkId::new(mode.as_str(), format!("n{n}_rk4x1_1ms")),
                |b| {
                    b.iter_custom(|iters| {
                        let mut p = plant.clone();
                        let start = Instant::now();
                        for _ in 0..iters {
                            p.step(black_box(&tau), DT, 1).expect("plant step");
                        }
                        let elapsed = start.elapsed();
                        black_box(p.q()[0]);
                        elapsed
                    })
                },
            );
        }
    }
    g.finish();
}

fn scenario(c: &mut Criterion) {
    let mut g = c.benchmark_group("scenario_10s");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(15));
    let cases: [(Schedule, Named); 3] = [
        (Schedule::Ground, Named::Farc),
        (Schedule::Space, Named::Farc),
        (Schedule::Ground, Named::Pd),
    ];
    for (schedule, named) in cases {
        let sc = Scenario::paper(schedule);
        let spec: ControllerSpec = named.spec(None);
        // Check once, outside timing, that the run completes.
        let summary = run_with(&sc, &spec, |_| {}).expect("scenario runs");
        assert!(summary.diverged.is_none(), "{:?}", summary.diverged);
        assert_eq!(summary.periods, sc.periods());
        g.bench_function(BenchmarkId::new(schedule.name(), named.slug()), |b| {
            b.iter(|| {
                let s = run_with(black_box(&sc), black_box(&spec), |_| {}).expect("scenario runs");
                black_box(s.periods)
            })
        });
    }
    g.finish();
}

criterion_group!(
    benches,
    farc_step,
    farc_scaling,
    pd_step,
    plant_step,
    runner_overhead,
    scenario
);
criterion_main!(benches);
