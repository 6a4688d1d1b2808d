//! Invariant: the per-period hot path of the controllers allocates nothing on the heap.
//! After construction (and, for FARC, one warm-up step), `FarcLaw::step`, `PdController::step`,
//! `Trajectory::sample` of the Table 2 circle and `ControlCore::period` (every trigger, with
//! fresh, stale and missing state and a failing step) make zero calls to the global
//! allocator (alloc, alloc_zeroed or realloc) over 1000 consecutive calls.
//!
//! A counting `#[global_allocator]` (`alloc_counter`) counts only while a thread-local
//! window is open on the calling thread, so the test harness's own allocations are not
//! counted.

use alloc_counter::{CountingAlloc, allocations_in};
use std::hint::black_box;

use farc_controller::period::{ControlCore, PeriodParams, Sample, Trigger, Wake};
use farc_controller::{
    Circle, FarcLaw, FarcParams, PdController, PdParams, RefSample, Trajectory, TrajectoryConfig,
};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

const STEPS: usize = 1000;
const DT: f64 = 1e-3;

/// A measured state near the reference: the reference plus a small, varying error.
fn measured(r: &RefSample, k: usize, q: &mut [f64], qd: &mut [f64]) {
    let e = 0.01 * (k as f64 * 0.37).sin();
    for i in 0..q.len() {
        q[i] = r.q[i] + e;
        qd[i] = r.qd[i] - 2.0 * e;
    }
}

#[test]
fn the_counter_sees_an_allocation() {
    // Guards against a counter that never counts (the tests below would then pass vacuously).
    let n = allocations_in(|| {
        black_box(Vec::<u64>::with_capacity(black_box(16)));
    });
    assert_eq!(n, 1);
}

#[test]
fn farc_step_allocates_nothing() {
    for params in [
        FarcParams::paper(2),
        FarcParams::paper_as_printed(2),
        FarcParams::table2(2),
        // Composite filters, the SPD projection and the outlier gate included.
        FarcParams::learning(2),
    ] {
        let circle = Circle::default();
        let mut law = FarcLaw::new(params).unwrap();
        let mut r = RefSample::zeros(2);
        let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
        circle.sample(0.0, &mut r);
        measured(&r, 0, &mut q, &mut qd);
        law.step(&q, &qd, &r, DT).unwrap(); // warm-up step, outside the window
        let n = allocations_in(|| {
            for k in 1..=STEPS {
                circle.sample(k as f64 * DT, &mut r);
                measured(&r, k, &mut q, &mut qd);
                let t = law.step(&q, &qd, &r, DT).unwrap();
                black_box(t.tau[0]);
            }
        });
        assert_eq!(n, 0, "FarcLaw::step allocated {n} times in {STEPS} steps");
        assert!(law.state().max_abs() > 0.0, "the law did adapt");
    }
}

#[test]
fn farc_step_allocates_nothing_for_three_joints() {
    let mut law = FarcLaw::new(FarcParams::paper(3)).unwrap();
    let mut r = RefSample::zeros(3);
    let (mut q, mut qd) = ([0.0; 3], [0.0; 3]);
    let at = |k: usize, r: &mut RefSample| {
        let t = k as f64 * DT;
        for i in 0..3 {
            r.q[i] = 0.3 * (t + i as f64).sin();
            r.qd[i] = 0.3 * (t + i as f64).cos();
            r.qdd[i] = -r.q[i];
        }
    };
    at(0, &mut r);
    measured(&r, 0, &mut q, &mut qd);
    law.step(&q, &qd, &r, DT).unwrap();
    let n = allocations_in(|| {
        for k in 1..=STEPS {
            at(k, &mut r);
            measured(&r, k, &mut q, &mut qd);
            black_box(law.step(&q, &qd, &r, DT).unwrap().tau[0]);
        }
    });
    assert_eq!(n, 0, "FarcLaw::step (n = 3) allocated {n} times");
}

#[test]
fn pd_step_allocates_nothing() {
    let circle = Circle::default();
    let mut pd = PdController::new(PdParams::paper()).unwrap();
    let mut r = RefSample::zeros(2);
    let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
    let n = allocations_in(|| {
        for k in 0..STEPS {
            circle.sample(k as f64 * DT, &mut r);
            measured(&r, k, &mut q, &mut qd);
            let t = pd.step(&q, &qd, &r).unwrap();
            black_box(t.tau[0]);
        }
    });
    assert_eq!(
        n, 0,
        "PdController::step allocated {n} times in {STEPS} steps"
    );
}

#[test]
fn circle_sample_allocates_nothing() {
    let circle = Circle::default();
    let config = TrajectoryConfig::default();
    let mut r = RefSample::zeros(2);
    let n = allocations_in(|| {
        for k in 0..STEPS {
            let t = k as f64 * DT;
            circle.sample(t, &mut r);
            black_box(r.q[0]);
            config.sample(t, &mut r);
            black_box(r.qdd[1]);
        }
    });
    assert_eq!(
        n, 0,
        "Trajectory::sample allocated {n} times in {STEPS} calls"
    );
}

#[test]
fn control_core_period_allocates_nothing_for_any_trigger_or_status() {
    const MS: i64 = 1_000_000;
    for trigger in [Trigger::Timer, Trigger::State, Trigger::SimClock] {
        let params = PeriodParams {
            trigger,
            rate_hz: 1000.0,
            state_timeout_s: 0.05,
            monitor_every: 10,
        };
        let mut core = ControlCore::<i64>::new(params, TrajectoryConfig::default(), 2).unwrap();
        let mut law = FarcLaw::new(FarcParams::paper(2)).unwrap();
        let circle = Circle::default();
        let mut r = RefSample::zeros(2);
        let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
        let wake = |ns: i64| match trigger {
            Trigger::Timer => Wake::Timer {
                deadline: ns,
                woke: ns,
                skipped: 0,
            },
            Trigger::State => Wake::State { now: ns },
            Trigger::SimClock => Wake::SimClock { clock: Some(ns) },
        };
        circle.sample(0.0, &mut r);
        measured(&r, 0, &mut q, &mut qd);
        let first = Sample {
            seq: 1,
            stamp: 0,
            received: 0,
            q: &q,
            qd: &qd,
        };
        core.period(&mut law, wake(0), Some(first)).unwrap(); // warm-up, outside the window
        let (mut sent, mut zero) = (0u32, 0u32);
        let n = allocations_in(|| {
            for k in 1..=STEPS as i64 {
                let t = k * MS;
                circle.sample(k as f64 * DT, &mut r);
                measured(&r, k as usize, &mut q, &mut qd);
                if k % 250 == 0 {
                    qd[1] = f64::NAN; // a step the law refuses: zero torque
                }
                // Periods 400..500: no new state (stale after 50 ms).
                let fresh = !(400..500).contains(&k);
                let s = Sample {
                    seq: if fresh { k as u64 + 1 } else { 400 },
                    stamp: if fresh { t } else { 399 * MS },
                    received: if fresh { t } else { 399 * MS },
                    q: &q,
                    qd: &qd,
                };
                let state = (!(600..=650).contains(&k)).then_some(s);
                if let Some(p) = core.period(&mut law, wake(t), state) {
                    black_box(p.tau[0]);
                    if p.status.is_law_torque() {
                        sent += 1;
                    } else {
                        zero += 1;
                    }
                }
            }
            black_box(core.stop()[0]);
        });
        assert_eq!(n, 0, "{trigger:?}: ControlCore::period allocated {n} times");
        assert!(
            sent > 800 && zero > 40,
            "{trigger:?}: {sent} law periods, {zero} zero"
        );
    }
}
