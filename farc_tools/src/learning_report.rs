//! The learning variant's report (`farc_offline learning`, committed as `docs/learning.md`):
//! what issue 14 C asks of `farc-learning`, measured on the offline closed loop against
//! the truth the plant knows, side by side with the other controllers.
//!
//! Deterministic: the same build gives the same numbers. Cases run on all cores
//! (`std::thread::scope`), each writes its own line; lines are joined in a fixed order.

use std::fmt::Write as _;
use std::thread;

use anyhow::Result;
use farc_controller::{FarcParams, PdParams};

use closed_loop::cases::{DisturbanceCase, Named, figure_eight, waypoints};
use closed_loop::metrics::{Metrics, MetricsAcc};
use closed_loop::runner::{
    ControllerSpec, Disturbance, Noise, RunSummary, Scenario, Schedule, run_with,
};

const LIMIT: f64 = 200.0;

fn noise(seed: u64, scale: f64) -> Option<Noise> {
    Some(Noise {
        q_std: 1e-4 * scale,
        qd_std: 1e-3 * scale,
        seed,
    })
}

fn measure(
    sc: &Scenario,
    spec: &ControllerSpec,
    windows: &[(f64, f64)],
) -> Result<(RunSummary, Vec<Metrics>)> {
    let n = sc.arm.n();
    let mut accs: Vec<MetricsAcc> = windows
        .iter()
        .map(|&(a, b)| MetricsAcc::new(n, a, b).with_limit(LIMIT))
        .collect();
    let s = run_with(sc, spec, |r| accs.iter_mut().for_each(|a| a.add(r)))?;
    Ok((s, accs.iter().map(MetricsAcc::finish).collect()))
}

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{:.4}", v * 1e3)
    } else {
        "—".into()
    }
}

fn f3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "—".into()
    }
}

fn verdict(s: &RunSummary) -> String {
    match &s.diverged {
        None => "ok".into(),
        Some(d) => format!("**diverged** at {:.1} s", d.t),
    }
}

/// Run `jobs` on all cores, keeping their order.
fn parallel(jobs: Vec<Job>) -> Result<Vec<String>> {
    let cores = thread::available_parallelism().map_or(1, |n| n.get());
    let mut out: Vec<Option<Result<String>>> = (0..jobs.len()).map(|_| None).collect();
    let queue = std::sync::Mutex::new(jobs.into_iter().enumerate().collect::<Vec<_>>());
    let results = std::sync::Mutex::new(Vec::new());
    thread::scope(|s| {
        for _ in 0..cores {
            s.spawn(|| {
                loop {
                    let job = queue.lock().unwrap().pop();
                    let Some((i, f)) = job else { break };
                    let r = f();
                    results.lock().unwrap().push((i, r));
                }
            });
        }
    });
    for (i, r) in results.into_inner().unwrap() {
        out[i] = Some(r);
    }
    out.into_iter().map(|r| r.expect("every job ran")).collect()
}

fn learning_spec(sc: &Scenario, limit: Option<f64>) -> ControllerSpec {
    Named::FarcLearning.spec_for_scenario(limit, sc)
}

fn scenario(schedule: Schedule, duration: f64, noise_scale: f64, seed: u64) -> Scenario {
    let mut sc = Scenario::paper(schedule);
    sc.duration = duration;
    sc.analyze_approximation = true;
    if noise_scale > 0.0 {
        sc.noise = noise(seed, noise_scale);
    }
    sc
}

type Job = Box<dyn FnOnce() -> Result<String> + Send>;
/// A named change of the paper's scenario.
type Variation = (&'static str, Box<dyn Fn(&mut Scenario) + Send + Sync>);

/// Section 1: the prediction error along the run, and U_hat, W_hat against the truth.
fn learning_jobs() -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    for (name, schedule) in [
        ("ground", Schedule::Ground),
        ("orbit", Schedule::Space),
        (
            "ground → orbit at 60 s",
            Schedule::GroundThenSpace { switch_at: 60.0 },
        ),
    ] {
        for noise_scale in [0.0, 1.0] {
            jobs.push(Box::new(move || {
                let sc = scenario(schedule, 180.0, noise_scale, 1);
                let wins: Vec<(f64, f64)> = [2.0, 10.0, 30.0, 60.0, 62.0, 120.0, 180.0]
                    .iter()
                    .map(|&t| (t - 2.0, t))
                    .collect();
                let (s, m) = measure(&sc, &learning_spec(&sc, Some(LIMIT)), &wins)?;
                let a = s.approx.unwrap_or_default();
                let cells: Vec<String> = m.iter().map(|m| f3(m.qdd_rel)).collect();
                Ok(format!(
                    "| {name} | {} | {} | {} | {} | {} |",
                    if noise_scale > 0.0 { "study's" } else { "none" },
                    cells.join(" | "),
                    f3(a.u_err_rms / a.u_rms),
                    f3(a.w_err_rms / a.w_rms),
                    verdict(&s)
                ))
            }));
        }
    }
    jobs
}

/// Section 2: freeze the adaptation at 60 s; a PD of the same feedback.
fn carries_jobs() -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    for (name, schedule) in [("ground", Schedule::Ground), ("orbit", Schedule::Space)] {
        jobs.push(Box::new(move || {
            let sc = scenario(schedule, 120.0, 1.0, 3);
            let win = [(80.0, 120.0)];
            let spec = learning_spec(&sc, Some(LIMIT));
            let (_, learn) = measure(&sc, &spec, &win)?;
            let mut frozen = sc.clone();
            frozen
                .disturbances
                .push(Disturbance::FreezeAdaptation { at: 60.0 });
            let (_, fr) = measure(&frozen, &spec, &win)?;
            let mut untrained = sc.clone();
            untrained
                .disturbances
                .push(Disturbance::FreezeAdaptation { at: 0.0 });
            let (_, none) = measure(&untrained, &spec, &win)?;
            let p = FarcParams::learning(2);
            let mut pd = PdParams::plain(p.beta * p.lambda[0], p.beta, 2);
            pd.torque_limit = vec![LIMIT; 2];
            let (_, pdm) = measure(&sc, &ControllerSpec::Pd(pd), &win)?;
            Ok(format!(
                "| {name} | {} | {} | {} | {} | {} | {} |",
                mm(learn[0].task_rms),
                f3(learn[0].qdd_rel),
                mm(fr[0].task_rms),
                f3(fr[0].qdd_rel),
                mm(none[0].task_rms),
                mm(pdm[0].task_rms)
            ))
        }));
    }
    jobs
}

/// Section 3: every controller through ground (0–120 s) then orbit (120–240 s), with
/// noise and the 200 N·m limit.
fn side_by_side_jobs() -> Vec<Job> {
    let p = FarcParams::learning(2);
    let (kp, kd) = (p.beta * p.lambda[0], p.beta);
    let mut pd_equal = PdParams::plain(kp, kd, 2);
    pd_equal.torque_limit = vec![LIMIT; 2];
    let controllers: Vec<(String, Option<ControllerSpec>, String)> = vec![
        (
            "FARC (as printed)".into(),
            Some(Named::FarcPrinted.spec(Some(LIMIT))),
            "≈ 25 000".into(),
        ),
        (
            "FARC (bounded)".into(),
            Some(Named::Farc.spec(Some(LIMIT))),
            String::new(),
        ),
        ("FARC (learning)".into(), None, String::new()),
        (
            format!("PD kp={kp:.0} kd={kd:.0} (learning's feedback)"),
            Some(ControllerSpec::Pd(pd_equal)),
            format!("{kp:.0}"),
        ),
        (
            "PD + gravity (paper)".into(),
            Some(Named::Pd.spec(Some(LIMIT))),
            "250".into(),
        ),
        (
            "PD kp=25000 kd=500 (Table 2's effective)".into(),
            Some(Named::PdEffective.spec(Some(LIMIT))),
            "25000".into(),
        ),
        (
            "Computed torque (true model)".into(),
            Some(Named::ComputedTorque.spec(Some(LIMIT))),
            "2500 / W".into(),
        ),
    ];
    controllers
        .into_iter()
        .map(|(label, spec, stiff)| -> Job {
            Box::new(move || {
                let sc = scenario(
                    Schedule::GroundThenSpace { switch_at: 120.0 },
                    240.0,
                    1.0,
                    1,
                );
                let spec = spec.unwrap_or_else(|| learning_spec(&sc, Some(LIMIT)));
                let (s, m) = measure(
                    &sc,
                    &spec,
                    &[(60.0, 120.0), (180.0, 240.0), (0.0, 240.0), (2.0, 240.0)],
                )?;
                let stiffness = if m[2].stiffness_max.is_finite() {
                    format!("{:.0}", m[2].stiffness_max)
                } else {
                    stiff
                };
                Ok(format!(
                    "| {label} | {stiffness} | {} | {} | {} | {} | {:.1} / {:.1} | {:.1} | {} |",
                    mm(m[0].task_rms),
                    mm(m[1].task_rms),
                    f3(m[0].qdd_rel),
                    f3(m[1].qdd_rel),
                    s.tau_peak[0],
                    s.tau_peak[1],
                    100.0 * m[3].saturated_fraction,
                    verdict(&s)
                ))
            })
        })
        .collect()
}

/// Section 4: delay and noise margins.
fn margin_jobs() -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    for (name, schedule) in [("ground", Schedule::Ground), ("orbit", Schedule::Space)] {
        for delay in [0usize, 2, 5, 7, 10] {
            jobs.push(Box::new(move || {
                let mut sc = scenario(schedule, 60.0, 1.0, 4);
                sc.delay_periods = delay;
                let (s, m) = measure(
                    &sc,
                    &learning_spec(&sc, Some(LIMIT)),
                    &[(30.0, 60.0), (10.0, 60.0)],
                )?;
                Ok(format!(
                    "| {name} | {delay} ms | study's | {} | {:.1} / {:.1} | {:.1} | {} |",
                    mm(m[0].task_rms),
                    m[1].tau_peak[0],
                    m[1].tau_peak[1],
                    100.0 * m[1].saturated_fraction,
                    verdict(&s)
                ))
            }));
        }
        jobs.push(Box::new(move || {
            let sc = scenario(schedule, 60.0, 10.0, 4);
            let (s, m) = measure(
                &sc,
                &learning_spec(&sc, Some(LIMIT)),
                &[(30.0, 60.0), (10.0, 60.0)],
            )?;
            Ok(format!(
                "| {name} | 0 ms | 10× | {} | {:.1} / {:.1} | {:.1} | {} |",
                mm(m[0].task_rms),
                m[1].tau_peak[0],
                m[1].tau_peak[1],
                100.0 * m[1].saturated_fraction,
                verdict(&s)
            ))
        }));
    }
    jobs
}

/// Section 5: recovery from what the live loop meets, after 60 s of learning.
fn recovery_jobs() -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    for what in DisturbanceCase::ALL {
        for (name, schedule) in [("ground", Schedule::Ground), ("orbit", Schedule::Space)] {
            jobs.push(Box::new(move || {
                let t_d = if what == DisturbanceCase::MovingStart {
                    0.0
                } else {
                    61.3
                };
                let mut sc = scenario(schedule, t_d + 30.0, 1.0, 6);
                sc.analyze_approximation = false;
                let undisturbed = sc.clone();
                let from = what.apply(&mut sc, t_d);
                let spec = learning_spec(&sc, Some(LIMIT));
                let wins = [
                    (from, from + 2.0),
                    (from + 2.0, from + 10.0),
                    (from + 10.0, from + 30.0),
                ];
                let (s, m) = measure(&sc, &spec, &wins)?;
                // A restart or a moving start forgets / has no model: compare with a fresh
                // start over the same stretch of its life.
                let fresh = matches!(
                    what,
                    DisturbanceCase::Restart | DisturbanceCase::MovingStart
                );
                let (_, m0) = if fresh {
                    measure(
                        &undisturbed,
                        &spec,
                        &[(0.0, 2.0), (2.0, 10.0), (10.0, 30.0)],
                    )?
                } else {
                    measure(&undisturbed, &spec, &wins)?
                };
                Ok(format!(
                    "| {} | {name} | {:.1} | {:.1} | {} | {} | {} | {} | {} | {} |",
                    what.name(),
                    100.0 * m[0].saturated_fraction,
                    100.0 * m[1].saturated_fraction,
                    mm(m[1].task_rms),
                    mm(m0[1].task_rms),
                    mm(m[2].task_rms),
                    mm(m0[2].task_rms),
                    if fresh {
                        "a fresh start"
                    } else {
                        "the undisturbed run"
                    },
                    verdict(&s)
                ))
            }));
        }
    }
    jobs
}

/// Section 6: trajectories, gravities and an arm it was not tuned on.
fn transfer_jobs() -> Vec<Job> {
    let mut jobs: Vec<Job> = Vec::new();
    let cases: Vec<Variation> = vec![
        ("circle (Table 2)", Box::new(|_sc: &mut Scenario| {})),
        (
            "figure-eight",
            Box::new(|sc: &mut Scenario| sc.trajectory = figure_eight()),
        ),
        (
            "waypoints",
            Box::new(|sc: &mut Scenario| sc.trajectory = waypoints()),
        ),
        (
            "Mars gravity (3.71 m/s²)",
            Box::new(|sc: &mut Scenario| sc.arm.gravity = [0.0, -3.71]),
        ),
        (
            "Moon gravity (1.62 m/s²)",
            Box::new(|sc: &mut Scenario| sc.arm.gravity = [0.0, -1.62]),
        ),
        (
            "second link 50 % heavier",
            Box::new(|sc: &mut Scenario| {
                sc.arm.links[1].mass *= 1.5;
                sc.arm.links[1].inertia *= 1.5;
            }),
        ),
        (
            "3-link arm (`three_link_arm.toml`, joint sinusoid)",
            Box::new(|sc: &mut Scenario| {
                sc.arm = plant_sim::ArmParams::from_toml_str(include_str!(
                    "../../plant_sim/config/three_link_arm.toml"
                ))
                .expect("the example arm file parses");
                sc.trajectory = closed_loop::cases::trajectory_for(3);
                sc.initial_error = vec![0.0; 3];
            }),
        ),
    ];
    let cases = std::sync::Arc::new(cases);
    for k in 0..cases.len() {
        for (name, schedule) in [("ground", Schedule::Ground), ("orbit", Schedule::Space)] {
            let cases = cases.clone();
            jobs.push(Box::new(move || {
                let (label, apply) = &cases[k];
                if label.contains("gravity") && schedule == Schedule::Space {
                    return Ok(String::new());
                }
                let mut sc = scenario(schedule, 120.0, 1.0, 2);
                apply(&mut sc);
                let spec = learning_spec(&sc, Some(LIMIT));
                let (s, m) = measure(&sc, &spec, &[(60.0, 120.0), (0.0, 120.0), (80.0, 120.0)])?;
                let mut frozen = sc.clone();
                frozen
                    .disturbances
                    .push(Disturbance::FreezeAdaptation { at: 60.0 });
                let (sf, mf) = measure(&frozen, &spec, &[(80.0, 120.0)])?;
                let (sd, md) = measure(
                    &sc,
                    &Named::Farc.spec_for_scenario(Some(LIMIT), &sc),
                    &[(60.0, 120.0)],
                )?;
                Ok(format!(
                    "| {label} | {name} | {} | {} | {:.1} / {:.1} | {} | {} / {} ({:.2}×) | {} | {} | {} |",
                    mm(m[0].task_rms),
                    f3(m[0].qdd_rel),
                    m[1].tau_peak[0],
                    m[1].tau_peak[1],
                    verdict(&s),
                    mm(m[2].task_rms),
                    mm(mf[0].task_rms),
                    mf[0].task_rms / m[2].task_rms,
                    verdict(&sf),
                    mm(md[0].task_rms),
                    verdict(&sd)
                ))
            }));
        }
    }
    jobs
}

/// The whole report.
pub fn report() -> Result<String> {
    let p = FarcParams::learning(2);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# The learning variant `farc-learning`: measured\n\n\
         Produced by `cargo run --release -p farc_tools --bin farc_offline -- learning --out docs/learning.md` \
         (deterministic; cases run on all cores). Design and stability argument: `docs/paper-notes.md`, \
         \"The learning variant\" (Eqs. L1–L14). Tests: `closed_loop/tests/learning.rs`.\n\n\
         Parameters (`FarcParams::learning_for`): β = {}, Λ = {}, α = {}, ε = {:e}; composite gain γ = {} 1/s, \
         filter a = {} rad/s, torque scale {} N·m, outlier threshold {} rad/s²; tracking-error rates λ_u = λ_w = {}; \
         integral action Λ_I = {} 1/s², |z_i| ≤ {} rad·s (Eq. L14); \
         `W_hat` rules symmetric with eigenvalues in [{}, {}], started at {}·I; fuzzy sets: {} per joint angle over the \
         reference's range ± {} rad, {} per rate over its range ± {} rad/s. Arm: Table 1; trajectory: the Table 2 \
         circle unless stated; 1 kHz, RK4; torque limit {LIMIT} N·m. \"Study's noise\": σ_q = 1e-4 rad, \
         σ_q̇ = 1e-3 rad/s.\n\n\
         **Prediction error** is measured against the plant's truth: RMS over the window of \
         |Û(x) + Ŵ(x)τ − q̈| / RMS |q̈|, with q̈ = U + Wτ of Eq. (8) at the true state and the applied torque.\n",
        p.beta,
        p.lambda[0],
        p.alpha[0],
        p.epsilon,
        p.composite.as_ref().map_or(0.0, |c| c.gain),
        p.composite.as_ref().map_or(0.0, |c| c.filter_bandwidth),
        p.composite.as_ref().map_or(0.0, |c| c.torque_scale),
        p.composite.as_ref().map_or(0.0, |c| c.outlier_threshold),
        p.lambda_u,
        p.integral.map_or(0.0, |i| i.rate),
        p.integral.map_or(0.0, |i| i.limit),
        p.w_spd.map_or(0.0, |b| b.w_min),
        p.w_spd.map_or(0.0, |b| b.w_max),
        p.w_init,
        farc_controller::law::LEARNING_Q_SETS,
        farc_controller::law::LEARNING_Q_MARGIN,
        farc_controller::law::LEARNING_QD_SETS,
        farc_controller::law::LEARNING_QD_MARGIN,
    );
    let sections: Vec<(String, Vec<Job>)> = vec![
        (
            "## 1. Learning: the prediction error along the run (2 s windows ending at t), 180 s\n\n\
             Û, Ŵ columns: RMS over the whole run of |Û − U| / RMS |U| and ‖Ŵ − W‖_F / RMS ‖W‖_F, W = M⁻¹ \
             (only the combination Û + Ŵτ is identifiable along one trajectory: see paper-notes).\n\n\
             Along the run, per second (the ground → orbit case with the study's noise; prediction, Û and Ŵ \
             against the truth, task error, stiffness, adaptive norms): \
             ![farc-learning along the run](figures/learning.png) (`docs/figures/learning.png`, written by the same \
             command).\n\n\
             | model | noise | 2 s | 10 s | 30 s | 60 s | 62 s | 120 s | 180 s | Û vs U | Ŵ vs W | run |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|"
                .into(),
            learning_jobs(),
        ),
        (
            "## 2. What carries the tracking: the adaptation frozen at 60 s (study's noise; RMS over [80, 120] s)\n\n\
             | model | learning: task RMS (mm) | prediction | frozen at 60 s: task RMS (mm) | prediction | no learned \
             model (the law frozen at 0 s: Û = 0, Ŵ = w_init·I, the same feedback and integral action): task RMS (mm) \
             | PD with the same stiffness and damping (kp = βΛ, kd = β): task RMS (mm) |\n|---|---|---|---|---|---|---|"
                .into(),
            carries_jobs(),
        ),
        (
            "## 3. Side by side: ground 0–120 s, then orbit 120–240 s (study's noise, 200 N·m limit)\n\n\
             Stiffness: the largest effective feedback stiffness along the run (`FarcLaw::effective_stiffness`, N·m/rad) \
             for the FARC variants, the gain kp for the PDs. At the limit: % of periods after 2 s.\n\n\
             | controller | stiffness | ground RMS [60, 120] s (mm) | orbit RMS [180, 240] s (mm) | prediction ground | \
             prediction orbit | peak τ1 / τ2 (N·m) | at the limit (%) | run |\n|---|---|---|---|---|---|---|---|---|"
                .into(),
            side_by_side_jobs(),
        ),
        (
            "## 4. Margins: transport delay and noise (60 s; RMS over [30, 60] s; peak and limit over [10, 60] s)\n\n\
             A delay d makes the arm lag its reference by about q̇·d (≈ 2.4 mm at 5 ms on the circle), whatever the \
             controller.\n\n\
             | model | delay | noise | task RMS (mm) | peak τ1 / τ2 (N·m) | at the limit (%) | run |\n\
             |---|---|---|---|---|---|---|"
                .into(),
            margin_jobs(),
        ),
        (
            "## 5. Recovery from what the live loop meets (study's noise; at t_d = 61.3 s, after 60 s of learning; \
             the moving start at 0)\n\n\
             | disturbance | model | at the limit [0, 2] s after (%) | at the limit [2, 10] s (%) | RMS [2, 10] s (mm) | \
             reference | RMS [10, 30] s (mm) | reference | reference is | run |\n|---|---|---|---|---|---|---|---|---|---|"
                .into(),
            recovery_jobs(),
        ),
        (
            "## 6. Transfer: trajectories, gravities and an arm the parameters were not chosen on (study's noise, \
             120 s; RMS and prediction over [60, 120] s)\n\n\
             The partition follows each reference's range (`FarcParams::learning_for`); every other parameter is the same. \
             The waypoint tour ends at 10 s and then holds its last point: over [60, 120] s the arm is at rest, \
             |q̈| ≈ 0 and the relative prediction error means little there. With the study's noise the prediction \
             error has a floor of ~0.13: the true q̈ contains the response to the noise fed back through β, which \
             a model that is not exact in W cannot predict sample by sample (without noise: §1). The 3-link arm's \
             partition has 5³·3³ = 3375 rules for Û and 125 for Ŵ.\n\n\
             Frozen: the adaptation frozen at 60 s, as in §2; RMS over [80, 120] s of the learning run / the frozen \
             run (their ratio).\n\n\
             | case | model | learning: task RMS (mm) | prediction | peak τ1 / τ2 (N·m) | run | [80, 120] s learning / \
             frozen at 60 s (mm) | run | bounded FARC: task RMS (mm) | run |\n\
             |---|---|---|---|---|---|---|---|---|---|"
                .into(),
            transfer_jobs(),
        ),
    ];
    for (header, jobs) in sections {
        let lines = parallel(jobs)?;
        let _ = writeln!(out, "{header}");
        for l in lines.iter().filter(|l| !l.is_empty()) {
            let _ = writeln!(out, "{l}");
        }
        let _ = writeln!(out);
    }
    Ok(out)
}

/// Per-second RMS of a run's learning against the plant's truth, for the figure.
#[derive(Default)]
struct Second {
    qdd_err2: f64,
    qdd_true2: f64,
    u_err2: f64,
    u_true2: f64,
    w_err2: f64,
    w_true2: f64,
    task2: f64,
    stiffness: f64,
    theta_u_norm: f64,
    theta_w_norm: f64,
    eps_hat_max: f64,
    rows: usize,
}

/// The figure of the learning along one run (`docs/figures/learning.png`): the ground →
/// orbit case of §1 (study's noise, seed 1, switch at 60 s), per second: the relative
/// prediction error, `Û` against `U` (absolute: in orbit `U` is small and a ratio means
/// little), `Ŵ` against `M⁻¹` (relative), the task error, the effective stiffness and every
/// adaptive norm.
pub fn figure(path: &std::path::Path) -> Result<()> {
    use crate::plots::{BLUE, GREEN, ORANGE, Panel, RED, Series, draw};
    let sc = scenario(Schedule::GroundThenSpace { switch_at: 60.0 }, 180.0, 1.0, 1);
    let spec = learning_spec(&sc, Some(LIMIT));
    let mut secs: Vec<Second> = (0..sc.duration.ceil() as usize)
        .map(|_| Second::default())
        .collect();
    let s = run_with(&sc, &spec, |r| {
        let k = (r.t as usize).min(secs.len() - 1);
        let w = &mut secs[k];
        if let Some(a) = r.analysis {
            w.qdd_err2 += a.qdd_err2;
            w.qdd_true2 += a.qdd_true2;
            w.u_err2 += a.u_err2;
            w.u_true2 += a.u_true2;
            w.w_err2 += a.w_err2;
            w.w_true2 += a.w_true2;
            w.stiffness = w.stiffness.max(a.stiffness);
        }
        w.task2 += r.task_error().powi(2);
        w.theta_u_norm = w.theta_u_norm.max(r.adaptive.theta_u_norm);
        w.theta_w_norm = w.theta_w_norm.max(r.adaptive.theta_w_norm);
        w.eps_hat_max = w.eps_hat_max.max(r.adaptive.eps_hat_max);
        w.rows += 1;
    })?;
    anyhow::ensure!(
        s.diverged.is_none(),
        "the figure's run diverged: {:?}",
        s.diverged
    );
    let t = |k: usize| k as f64 + 0.5;
    let series = |label: &str, color, f: &dyn Fn(&Second) -> f64| Series {
        label: label.into(),
        color,
        dashed: false,
        points: secs
            .iter()
            .enumerate()
            .filter(|(_, w)| w.rows > 0)
            .map(|(k, w)| (t(k), f(w)))
            .collect(),
    };
    let panel = |title: &str, y: &str, series: Vec<Series>| Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y.into(),
        series,
        equal_aspect: false,
        marks: vec![(60.0, "switch to orbit".into())],
    };
    let rel = |a: f64, b: f64| (a / b.max(1e-300)).sqrt();
    // ASCII labels: the embedded font has no combining accents, double bars or Greek.
    let rms = |a: f64, rows: usize| (a / rows.max(1) as f64).sqrt();
    let panels = vec![
        panel(
            "prediction error |U_hat + W_hat tau - qdd| / |qdd| (RMS per second)",
            "log10",
            vec![series("prediction", BLUE, &|w| {
                rel(w.qdd_err2, w.qdd_true2).log10()
            })],
        ),
        panel(
            "U_hat against U (RMS per second)",
            "rad/s^2",
            vec![
                series("|U_hat - U|", RED, &|w| rms(w.u_err2, w.rows)),
                series("|U|", BLUE, &|w| rms(w.u_true2, w.rows)),
            ],
        ),
        panel(
            "W_hat against W = M^-1 (RMS per second)",
            "relative",
            vec![series("||W_hat - W||_F / ||W||_F", GREEN, &|w| {
                rel(w.w_err2, w.w_true2)
            })],
        ),
        panel(
            "task error (RMS per second)",
            "mm",
            vec![series("task", BLUE, &|w| 1e3 * rms(w.task2, w.rows))],
        ),
        panel(
            "effective feedback stiffness (largest per second)",
            "N m/rad",
            vec![series("stiffness", ORANGE, &|w| w.stiffness)],
        ),
        panel(
            "adaptive norms (largest per second)",
            "Frobenius",
            vec![
                series("||theta_u||", RED, &|w| w.theta_u_norm),
                series("||theta_w||", GREEN, &|w| w.theta_w_norm),
            ],
        ),
        panel(
            "largest robust-gain estimate (per second)",
            "eps_hat",
            vec![series("eps_hat max", BLUE, &|w| w.eps_hat_max)],
        ),
    ];
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    draw(
        path,
        "farc-learning on the circle: ground, then orbit from 60 s (study's noise, 200 N m limit)",
        &panels,
        2,
        (1400, 1300),
    )
}
