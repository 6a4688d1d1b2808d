//! Instruction-count driver for callgrind: runs one routine of `offline_core` a given
//! number of times after the same set-up, so that
//! `(Ir(routine, N) - Ir(routine, 0)) / N` is its instruction count per call, free of the
//! timing noise of a shared machine (`valgrind --tool=callgrind` counts instructions; it
//! says nothing about cache misses or the CPU's instruction-level parallelism).
//!
//! ```text
//! cargo bench -p closed_loop --bench ir_driver --no-run   # prints the executable's path
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null <exe> farc_n2 10000
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null <exe> farc_n2 0
//! ```
//!
//! Routines: see [`ROUTINES`]. Run by `cargo bench` (which passes `--bench`) it runs every
//! routine a few times and exits, as a smoke test.

mod common;

use std::hint::black_box;

use closed_loop::cases::Named;
use closed_loop::runner::{Scenario, Schedule, run_with};
use common::{DT, WarmLaw, farc_with_sets, moving_plant, warm_law};
use farc_controller::{
    FarcParams, PdController, PdParams, RefSample, Trajectory, TrajectoryConfig,
};
use plant_sim::Mode;

const ROUTINES: &[&str] = &[
    "farc_n2",
    "farc_printed_n2",
    "farc_n3",
    "farc_sets2",
    "farc_sets3",
    "farc_sets4",
    "farc_sets5",
    "pd_n2",
    "plant_ground_n2",
    "plant_space_n2",
    "plant_ground_n3",
    "plant_space_n3",
    "adaptive_max_abs",
    "circle_sample",
    "scenario_ground_farc",
    "scenario_space_farc",
    "scenario_ground_pd",
];

fn farc(mut w: WarmLaw, iters: u64) {
    for _ in 0..iters {
        let t = w
            .law
            .step(
                black_box(&w.q),
                black_box(&w.qd),
                black_box(&w.reference),
                DT,
            )
            .expect("FARC step");
        black_box(t.tau[0]);
    }
}

fn plant(n: usize, mode: Mode, iters: u64) {
    let mut p = moving_plant(n, mode);
    let tau = vec![0.0; n];
    for _ in 0..iters {
        p.step(black_box(&tau), DT, 1).expect("plant step");
    }
    black_box(p.q()[0]);
}

fn scenario(schedule: Schedule, named: Named, iters: u64) {
    let sc = Scenario::paper(schedule);
    let spec = named.spec(None);
    for _ in 0..iters {
        let s = run_with(black_box(&sc), black_box(&spec), |_| {}).expect("scenario runs");
        assert!(s.diverged.is_none());
        black_box(s.periods);
    }
}

fn run(routine: &str, iters: u64) {
    match routine {
        "farc_n2" => farc(warm_law(FarcParams::paper(2)), iters),
        "farc_printed_n2" => farc(warm_law(FarcParams::paper_as_printed(2)), iters),
        "farc_n3" => farc(warm_law(FarcParams::paper(3)), iters),
        "farc_sets2" => farc(warm_law(farc_with_sets(2)), iters),
        "farc_sets3" => farc(warm_law(farc_with_sets(3)), iters),
        "farc_sets4" => farc(warm_law(farc_with_sets(4)), iters),
        "farc_sets5" => farc(warm_law(farc_with_sets(5)), iters),
        "pd_n2" => {
            let mut pd = PdController::new(PdParams::paper()).expect("valid PD parameters");
            let mut r = RefSample::zeros(2);
            TrajectoryConfig::default().sample(0.1, &mut r);
            let q: Vec<f64> = r.q.iter().map(|v| v + 0.01).collect();
            let qd: Vec<f64> = r.qd.iter().map(|v| v - 0.02).collect();
            for _ in 0..iters {
                let t = pd
                    .step(black_box(&q), black_box(&qd), black_box(&r))
                    .expect("PD step");
                black_box(t.tau[0]);
            }
        }
        "plant_ground_n2" => plant(2, Mode::Ground, iters),
        "plant_space_n2" => plant(2, Mode::Space, iters),
        "plant_ground_n3" => plant(3, Mode::Ground, iters),
        "plant_space_n3" => plant(3, Mode::Space, iters),
        "adaptive_max_abs" => {
            let w = warm_law(FarcParams::paper(2));
            for _ in 0..iters {
                black_box(black_box(&w.law).state().max_abs());
            }
        }
        "circle_sample" => {
            let traj = TrajectoryConfig::default();
            let mut r = RefSample::zeros(2);
            for k in 0..iters {
                traj.sample(black_box(k as f64 * DT), &mut r);
                black_box(r.qdd[1]);
            }
        }
        "scenario_ground_farc" => scenario(Schedule::Ground, Named::Farc, iters),
        "scenario_space_farc" => scenario(Schedule::Space, Named::Farc, iters),
        "scenario_ground_pd" => scenario(Schedule::Ground, Named::Pd, iters),
        other => {
            eprintln!("unknown routine '{other}'; one of: {}", ROUTINES.join(", "));
            std::process::exit(2);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let positional: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    match positional.as_slice() {
        [routine, iters] => {
            let iters: u64 = iters.parse().expect("iteration count");
            run(routine, iters);
        }
        [] => {
            // `cargo bench` (with `--bench`, maybe a filter-less run): a smoke test.
            for r in ROUTINES {
                run(r, 2);
            }
            println!(
                "ir_driver: {} routines ran; usage: ir_driver <routine> <iters>",
                ROUTINES.len()
            );
        }
        _ => {
            eprintln!(
                "usage: ir_driver <routine> <iters>; routines: {}",
                ROUTINES.join(", ")
            );
            std::process::exit(2);
        }
    }
}
