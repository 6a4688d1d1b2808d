//! Which FARC variant rides through the live loop's stalls (`docs/paper-notes.md`, L11):
//! the runs of `closed_loop/tests/stalls.rs` (the whole loop not scheduled for 5 ms to
//! `--max-stall` s at random times about twice a second, the plant moving on under the
//! last torque), for each case and variant the task RMS over `[1, dur)` s and the periods at
//! the 200 N m limit, without stalls (`calm`) and with the stalls of each seed.
//!
//! `cargo run --release -p closed_loop --example stall_variants -- [--dur T]
//!  [--max-stall S] [--seeds N] [--delay PERIODS] [--late] [--unstamped]
//!  [--cases ground3,...] [--variants default,psd,freeze,psd-freeze,learning]`
//!
//! `--late`: bursts of late delivery instead of stalls (`Disturbance::Late`: for 5-50 ms
//! every state arrives 2 ms to `--max-stall` late, at the stalls' random times);
//! `--unstamped`: the states' stamps are their receipts, so the controller cannot tell a
//! late state (the receipt-time rule); `--with-stalls` (with `--late`): the stalls of 5-30 ms
//! too, drawn independently.
//!
//! Cases: `ground` / `orbit` / `switch` (the paper's circle), `fig8` (figure-eight on the
//! ground), `ground3` / `orbit3` (the 3-link arm). Variants: `default` (`farc`), `psd` (the
//! default with every rule's `W_k` kept symmetric positive semidefinite, Eq. L6 with
//! `w_min = 0`, `w_max` = the `theta_w` box), `freeze` (the default with
//! `freeze_when_saturated`), `psd-freeze` (both), `learning` (`farc-learning`).
use std::thread;

use closed_loop::cases::{Named, figure_eight, trajectory_for};
use closed_loop::runner::{ControllerSpec, Disturbance, Scenario, Schedule, run_with};
use farc_controller::SpdBounds;
use farc_controller::law::BOUNDED_THETA_W_BOX;
use plant_sim::ArmParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const LIMIT: f64 = 200.0;

#[derive(Debug, Clone, Copy)]
enum Variant {
    Default,
    Psd,
    Freeze,
    PsdFreeze,
    Learning,
}

impl Variant {
    fn parse(s: &str) -> Variant {
        match s {
            "default" => Variant::Default,
            "psd" => Variant::Psd,
            "freeze" => Variant::Freeze,
            "psd-freeze" => Variant::PsdFreeze,
            "learning" => Variant::Learning,
            other => panic!("no variant {other:?}"),
        }
    }
}

/// The stalls of `closed_loop/tests/stalls.rs` (same seeds, same draws for `max` = 30 ms);
/// with `late`, instead, bursts of late delivery: the states arrive 2 ms to `max` late for
/// 5-50 ms, at the same random times.
fn random_stalls(seed: u64, end: f64, max: f64, late: bool) -> Vec<Disturbance> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut t = 1.0;
    loop {
        t += -0.5 * (1.0 - rng.random::<f64>()).ln();
        let (duration, latency) = if late {
            (
                rng.random_range(0.005..=0.050),
                rng.random_range(0.002..=max),
            )
        } else {
            (rng.random_range(0.005..=max), 0.0)
        };
        if t + duration >= end {
            return out;
        }
        out.push(if late {
            Disturbance::Late {
                from: t,
                duration,
                latency,
            }
        } else {
            Disturbance::Stall { from: t, duration }
        });
        t += duration;
    }
}

fn case(
    name: &str,
    duration: f64,
    delay: usize,
    stamped: bool,
    v: Variant,
) -> (Scenario, ControllerSpec) {
    let mut sc = match name {
        "ground" | "fig8" | "ground3" => Scenario::paper(Schedule::Ground),
        "orbit" | "orbit3" => Scenario::paper(Schedule::Space),
        "switch" => Scenario::paper(Schedule::GroundThenSpace {
            switch_at: duration / 2.0,
        }),
        other => panic!("no case {other:?}"),
    };
    sc.duration = duration;
    sc.delay_periods = delay;
    sc.stamped_states = stamped;
    if name == "fig8" {
        sc.trajectory = figure_eight();
    }
    if name.ends_with('3') {
        sc.arm =
            ArmParams::from_toml_str(include_str!("../../plant_sim/config/three_link_arm.toml"))
                .expect("the example arm file is valid");
        sc.trajectory = trajectory_for(3);
        sc.initial_error = vec![0.0; 3];
    }
    let mut spec = match v {
        Variant::Learning => Named::FarcLearning.spec_for_scenario(Some(LIMIT), &sc),
        _ => Named::Farc.spec_for(Some(LIMIT), &sc.arm),
    };
    if let ControllerSpec::Farc(p) = &mut spec {
        if matches!(v, Variant::Psd | Variant::PsdFreeze) {
            p.w_spd = Some(SpdBounds {
                w_min: 0.0,
                w_max: BOUNDED_THETA_W_BOX,
            });
        }
        if matches!(v, Variant::Freeze | Variant::PsdFreeze) {
            p.robustness.freeze_when_saturated = true;
        }
    }
    (sc, spec)
}

/// (task RMS \[m\], periods at the limit, largest adaptive estimate) over `[1, duration)`.
fn measure(sc: &Scenario, spec: &ControllerSpec, stalls: Vec<Disturbance>) -> (f64, usize, f64) {
    let mut sc = sc.clone();
    sc.disturbances = stalls;
    let (mut sum, mut n, mut sat, mut amax) = (0.0, 0usize, 0usize, 0.0f64);
    run_with(&sc, spec, |r| {
        if r.t >= 1.0 {
            sum += r.task_error().powi(2);
            n += 1;
            if r.tau.iter().any(|t| t.abs() >= LIMIT - 1e-9) {
                sat += 1;
            }
            amax = amax.max(r.adaptive_max);
        }
    })
    .expect("the scenario is valid");
    ((sum / n.max(1) as f64).sqrt(), sat, amax)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .map(|i| args[i + 1].clone())
    };
    let duration: f64 = get("--dur").map_or(30.0, |s| s.parse().unwrap());
    let max_stall: f64 = get("--max-stall").map_or(0.030, |s| s.parse().unwrap());
    let seeds: u64 = get("--seeds").map_or(8, |s| s.parse().unwrap());
    let delay: usize = get("--delay").map_or(0, |s| s.parse().unwrap());
    let late = args.iter().any(|a| a == "--late");
    let stamped = !args.iter().any(|a| a == "--unstamped");
    let both = late && args.iter().any(|a| a == "--with-stalls");
    let cases: Vec<String> = get("--cases")
        .unwrap_or_else(|| "ground,orbit,switch,fig8,orbit3,ground3".into())
        .split(',')
        .map(str::to_string)
        .collect();
    let variants: Vec<Variant> = get("--variants")
        .unwrap_or_else(|| "default,psd,freeze,psd-freeze,learning".into())
        .split(',')
        .map(Variant::parse)
        .collect();
    println!(
        "{duration} s, {} {:.0} ms, {seeds} seeds, delay {delay} periods, stamped states: {stamped}",
        if late {
            "late delivery (5-50 ms bursts), latency 2 ms to"
        } else {
            "stalls 5 ms to"
        },
        max_stall * 1e3
    );
    println!(
        "| case | variant | calm: RMS mm, periods at limit | per seed: RMS mm (periods at limit) |"
    );
    println!("|---|---|---|---|");
    let mut handles = Vec::new();
    for name in &cases {
        for &v in &variants {
            let name = name.clone();
            handles.push(thread::spawn(move || {
                let (sc, spec) = case(&name, duration, delay, stamped, v);
                let calm = measure(&sc, &spec, Vec::new());
                let per_seed: Vec<String> = (1..=seeds)
                    .map(|seed| {
                        let mut d = random_stalls(seed, duration, max_stall, late);
                        if both {
                            d.extend(random_stalls(seed + 1000, duration, 0.030, false));
                        }
                        let m = measure(&sc, &spec, d);
                        format!("{:.2} ({})", m.0 * 1e3, m.1)
                    })
                    .collect();
                format!(
                    "| {name} | {v:?} | {:.2}, {} | {} |",
                    calm.0 * 1e3,
                    calm.1,
                    per_seed.join(", ")
                )
            }));
        }
    }
    for h in handles {
        println!("{}", h.join().expect("a run panicked"));
    }
}
