//! What carries the tracking of `farc-learning` as its adaptation rates change
//! (`docs/paper-notes.md`, L10): one run adapting, one with the adaptation frozen at
//! `--freeze` s, RMS task error over `[freeze + 20, dur]` s of each, and their ratio.
//!
//! `cargo run --release -p closed_loop --example learning_rates -- [--gamma G] [--lt L]
//!  [--seed S] [--noise SCALE] [--orbit] [--fig8] [--heavy] [--qsets K] [--qdsets K] [--wps W]
//!  [--freeze T] [--dur T] [--ki LAMBDA_I [--zmax Z] | --no-integral]
//!  [--anneal [--gf G] [--ta T] [--kappa K] [--ts T] [--tl T]] [--identifier [--g0 G] [--g1 G] [--tid T]]`
//!
//! `--gamma`: composite gain γ (1/s); `--lt`: the tracking-error rates λ_u = λ_w (`--lw`
//! sets λ_w alone); `--qsets`/`--qdsets`/`--wps`: sets per angle / per rate and width per
//! spacing of the partition (over the same range); `--ki`/`--zmax`: the integral action's
//! `Lambda_I` and bound on `|z|` (Eq. L14), `--no-integral` without it.
use closed_loop::cases::Named;
use closed_loop::metrics::MetricsAcc;
use closed_loop::runner::{ControllerSpec, Disturbance, Noise, Scenario, Schedule, run_with};
use farc_controller::fuzzy::GaussianSet;

fn respread(sets: &mut [Vec<GaussianSet>], k: usize, width_per_spacing: f64) {
    for s in sets.iter_mut() {
        let lo = s.first().unwrap().centre;
        let hi = s.last().unwrap().centre;
        let spacing = (hi - lo) / (k - 1) as f64;
        *s = (0..k)
            .map(|i| GaussianSet {
                centre: lo + spacing * i as f64,
                width: width_per_spacing * spacing,
            })
            .collect();
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str, d: f64| -> f64 {
        args.iter()
            .position(|a| a == k)
            .map(|i| args[i + 1].parse().unwrap())
            .unwrap_or(d)
    };
    let space = args.iter().any(|a| a == "--orbit");
    let noise = get("--noise", 1.0);
    let seed = get("--seed", 3.0) as u64;
    let freeze = get("--freeze", 60.0);
    let dur = get("--dur", 120.0);
    let mut sc = Scenario::paper(if space {
        Schedule::Space
    } else {
        Schedule::Ground
    });
    sc.duration = dur;
    sc.analyze_approximation = true;
    if args.iter().any(|a| a == "--fig8") {
        sc.trajectory = closed_loop::cases::figure_eight();
    }
    if args.iter().any(|a| a == "--heavy") {
        sc.arm.links[1].mass *= 1.5;
        sc.arm.links[1].inertia *= 1.5;
    }
    if noise > 0.0 {
        sc.noise = Some(Noise {
            q_std: 1e-4 * noise,
            qd_std: 1e-3 * noise,
            seed,
        });
    }
    let ControllerSpec::Farc(mut p) = Named::FarcLearning.spec_for_scenario(Some(200.0), &sc)
    else {
        unreachable!("farc-learning is a FARC law")
    };
    let lt = get("--lt", p.lambda_u);
    p.lambda_u = lt;
    p.lambda_w = get("--lw", lt);
    if let Some(c) = p.composite.as_mut() {
        c.gain = get("--gamma", c.gain);
        c.filter_bandwidth = get("--a", c.filter_bandwidth);
        if args.iter().any(|a| a == "--anneal") {
            c.schedule = Some(farc_controller::composite::GainSchedule {
                final_gain: get("--gf", 20.0),
                anneal_time: get("--ta", 10.0),
                reset_ratio: get("--kappa", 4.0),
                short_time: get("--ts", 0.5),
                long_time: get("--tl", 20.0),
            });
        }
        if args.iter().any(|a| a == "--identifier") {
            let id = farc_controller::law::learning_identifier();
            c.identifier = Some(farc_controller::composite::Identifier {
                initial_gain: get("--g0", id.initial_gain),
                final_gain: get("--g1", id.final_gain),
                anneal_time: get("--tid", id.anneal_time),
            });
        }
    }
    let ki = get("--ki", 0.0);
    if args.iter().any(|a| a == "--no-integral") {
        p.integral = None;
    } else if ki > 0.0 {
        p.integral = Some(farc_controller::law::IntegralAction {
            rate: ki,
            limit: get("--zmax", farc_controller::law::LEARNING_INTEGRAL_LIMIT),
        });
    }
    p.alpha = vec![get("--alpha", p.alpha[0]); 2];
    p.beta = get("--beta", p.beta);
    let qk = get("--qsets", 5.0) as usize;
    let dk = get("--qdsets", 3.0) as usize;
    let wps = get("--wps", 0.6);
    let (nq, rest) = p.fuzzy_u.sets.split_at_mut(2);
    respread(nq, qk, wps);
    respread(rest, dk, wps);
    respread(&mut p.fuzzy_w.sets, qk, wps);
    let spec = ControllerSpec::Farc(p.clone());
    let win = (freeze + 20.0, dur);
    let run = |sc: &Scenario| -> anyhow::Result<(f64, f64, f64)> {
        let mut acc = MetricsAcc::new(2, win.0, win.1).with_limit(200.0);
        let s = run_with(sc, &spec, |r| acc.add(r))?;
        let m = acc.finish();
        let a = s.approx.unwrap_or_default();
        Ok((m.task_rms * 1e3, m.qdd_rel, a.u_err_rms / a.u_rms))
    };
    let learn = run(&sc)?;
    let mut fz = sc.clone();
    fz.disturbances
        .push(Disturbance::FreezeAdaptation { at: freeze });
    let fr = run(&fz)?;
    println!(
        "args {:?}\n  learning {:.4} mm pred {:.3} u {:.3} | frozen@{freeze} {:.4} mm pred {:.3} | ratio {:.2}",
        &args[1..],
        learn.0,
        learn.1,
        learn.2,
        fr.0,
        fr.1,
        fr.0 / learn.0
    );
    Ok(())
}
