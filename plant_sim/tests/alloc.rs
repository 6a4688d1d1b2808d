//! Invariant: the simulated plant's per-period hot path allocates nothing on the heap.
//! After construction, `Plant::step` (ground and free-floating, one and several RK4
//! sub-steps) and `Plant::true_u_w` (both modes, into preallocated outputs) make zero calls
//! to the global allocator (alloc, alloc_zeroed or realloc) over 1000 consecutive calls.
//!
//! A counting `#[global_allocator]` (`alloc_counter`) counts only while a thread-local
//! window is open on the calling thread, so the test harness's own allocations are not
//! counted.

use alloc_counter::{CountingAlloc, allocations_in};
use std::hint::black_box;

use nalgebra::DMatrix;
use plant_sim::{ArmParams, LinkParams, Mode, Plant};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

const STEPS: usize = 1000;
const DT: f64 = 1e-3;

/// The paper's arm, with a third link appended for `n = 3`.
fn arm(n: usize) -> ArmParams {
    let mut p = ArmParams::paper();
    while p.links.len() < n {
        p.links.push(LinkParams {
            a: 0.5,
            b: 0.5,
            mass: 3.0,
            inertia: 0.25,
        });
    }
    p
}

/// A plant of `n` joints in `mode`, moving (q, qd away from zero).
fn moving_plant(n: usize, mode: Mode) -> Plant {
    let mut plant = Plant::new(arm(n), mode).unwrap();
    let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.4 * i as f64).collect();
    let qd: Vec<f64> = (0..n).map(|i| 0.5 - 0.3 * i as f64).collect();
    plant.reset(&q, &qd).unwrap();
    plant
}

/// A stack-only PD torque toward `q = 0.5` so the motion stays bounded.
fn torque(plant: &Plant, tau: &mut [f64]) {
    for (i, t) in tau.iter_mut().enumerate() {
        *t = 50.0 * (0.5 - plant.q()[i]) - 5.0 * plant.qd()[i];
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
fn plant_step_allocates_nothing_in_either_mode() {
    for n in [2, 3] {
        for mode in [Mode::Ground, Mode::Space] {
            for substeps in [1, 4] {
                let mut plant = moving_plant(n, mode);
                let mut tau = [0.0; 3];
                let tau = &mut tau[..n];
                let count = allocations_in(|| {
                    for _ in 0..STEPS {
                        torque(&plant, tau);
                        plant.step(tau, DT, substeps).unwrap();
                    }
                    black_box(plant.q()[0]);
                });
                assert_eq!(
                    count, 0,
                    "Plant::step ({mode}, n = {n}, {substeps} sub-steps) allocated {count} times"
                );
                assert!((plant.t() - STEPS as f64 * DT).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn plant_step_allocates_nothing_across_a_mode_switch() {
    let mut plant = moving_plant(2, Mode::Ground);
    let mut tau = [0.0; 2];
    let count = allocations_in(|| {
        for k in 0..STEPS {
            if k == STEPS / 2 {
                plant.set_mode(Mode::Space);
            }
            torque(&plant, &mut tau);
            plant.step(&tau, DT, 1).unwrap();
        }
    });
    assert_eq!(
        count, 0,
        "Plant::step with a switch allocated {count} times"
    );
    assert_eq!(plant.mode(), Mode::Space);
}

#[test]
fn true_u_w_allocates_nothing_in_either_mode() {
    for n in [2, 3] {
        for mode in [Mode::Ground, Mode::Space] {
            let mut plant = moving_plant(n, mode);
            let mut u = vec![0.0; n];
            let mut w = DMatrix::zeros(n, n);
            let mut tau = [0.0; 3];
            let tau = &mut tau[..n];
            let count = allocations_in(|| {
                for _ in 0..STEPS {
                    plant.true_u_w(&mut u, &mut w).unwrap();
                    black_box((u[0], w[(0, 0)]));
                    torque(&plant, tau);
                    plant.step(tau, DT, 1).unwrap();
                }
            });
            assert_eq!(
                count, 0,
                "Plant::true_u_w ({mode}, n = {n}) allocated {count} times"
            );
            assert!(w[(0, 0)] > 0.0, "W is positive definite");
        }
    }
}
