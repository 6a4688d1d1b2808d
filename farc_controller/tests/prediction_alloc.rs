//! Invariant: `PredictionMonitor::update` and its readings allocate nothing on the heap
//! after construction: 5000 updates (more than two windows, so the ring wraps and is
//! re-summed) with a live FARC law's `u_hat`, `w_hat` and `tau` make zero calls to the
//! global allocator.

use alloc_counter::{CountingAlloc, allocations_in};
use std::hint::black_box;

use farc_controller::prediction::PredictionMonitor;
use farc_controller::{Circle, FarcLaw, FarcParams, RefSample, Trajectory};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn prediction_update_allocates_nothing() {
    let dt = 1e-3;
    let circle = Circle::default();
    let mut law = FarcLaw::new(FarcParams::paper(2)).unwrap();
    let mut mon = PredictionMonitor::new(2, 20.0, 2000);
    let mut r = RefSample::zeros(2);
    let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
    circle.sample(0.0, &mut r);
    law.step(&r.q, &r.qd, &r, dt).unwrap();
    let n = allocations_in(|| {
        for k in 1..=5000 {
            circle.sample(k as f64 * dt, &mut r);
            let e = 0.01 * (k as f64 * 0.37).sin();
            for i in 0..2 {
                q[i] = r.q[i] + e;
                qd[i] = r.qd[i] - 2.0 * e;
            }
            let t = law.step(&q, &qd, &r, dt).unwrap();
            mon.update(&qd, t.u_hat.as_slice(), &t.w_hat, t.tau.as_slice(), dt);
            black_box(mon.relative_rms());
            black_box(mon.measured_rms());
        }
    });
    assert_eq!(
        n, 0,
        "PredictionMonitor allocated {n} times in 5000 updates"
    );
    assert!(mon.relative_rms().is_some_and(f64::is_finite));
}
