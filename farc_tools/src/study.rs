//! The reproduction study: every case the paper claims or the project requires, measured,
//! written as a Markdown report (`farc_offline study`, committed as `docs/results.md`).

use std::fmt::Write as _;

use anyhow::Result;
use farc_controller::{FarcParams, TrajectoryConfig};

use closed_loop::cases::{DisturbanceCase, Named};
use closed_loop::metrics::{Metrics, delay_margin, measure};
use closed_loop::runner::{ControllerSpec, Noise, RunSummary, Scenario, Schedule};

/// In the study's output file, everything from this line on is kept when the study is
/// rerun (sections measured by other commands, each with its command).
pub const KEPT_MARKER: &str = "<!-- kept by `farc_offline study`:";

/// The new report followed by the part of the old file from [`KEPT_MARKER`] on, if any.
pub fn keep_marked_sections(mut report: String, old: &str) -> String {
    if let Some(i) = old.find(KEPT_MARKER) {
        if !report.ends_with('\n') {
            report.push('\n');
        }
        report.push_str(&old[i..]);
    }
    report
}

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{:.4}", v * 1e3)
    } else {
        "—".into()
    }
}

fn verdict(s: &RunSummary) -> String {
    match &s.diverged {
        None => "ok".into(),
        Some(d) => format!("**diverged** at {:.3} s", d.t),
    }
}

fn row(out: &mut String, label: &str, s: &RunSummary, m: &Metrics) {
    let _ = writeln!(
        out,
        "| {label} | {} | {} | {} | {} | {} | {:.1} / {:.1} | {} |",
        mm(m.task_rms),
        mm(m.task_max),
        mm(m.joint_rms[0]),
        mm(m.joint_rms[1]),
        mm(m.joint_max[0].max(m.joint_max[1])),
        s.tau_peak[0],
        s.tau_peak[1],
        verdict(s)
    );
}

const HEADER: &str = "| case | task RMS (mm) | task max (mm) | q1 RMS (mrad) | q2 RMS (mrad) | joint max (mrad) | peak τ1 / τ2 (N·m) | run |\n|---|---|---|---|---|---|---|---|";

/// A report in the order it is read: fixed text and jobs that compute their text, run by
/// [`Plan::run`] on several threads. Each job is independent and deterministic, and the
/// parts are joined in the order they were added, so the report is byte-identical
/// whatever the number of threads and whichever job finishes first.
pub struct Plan<'a> {
    parts: Vec<Part<'a>>,
}

type Job<'a> = Task<'a, Result<String>>;

/// A task of [`run_jobs`].
pub type Task<'a, T> = Box<dyn FnOnce() -> T + Send + 'a>;

enum Part<'a> {
    Text(String),
    Job(Job<'a>),
}

impl<'a> Plan<'a> {
    pub fn new() -> Self {
        Plan { parts: Vec::new() }
    }

    /// Appends fixed text.
    pub fn text(&mut self, s: impl Into<String>) {
        self.parts.push(Part::Text(s.into()));
    }

    /// Appends `s` and a newline.
    pub fn line(&mut self, s: &str) {
        self.text(format!("{s}\n"));
    }

    /// Appends the text a job will compute.
    pub fn job(&mut self, f: impl FnOnce() -> Result<String> + Send + 'a) {
        self.parts.push(Part::Job(Box::new(f)));
    }

    /// Jobs in the plan.
    pub fn jobs(&self) -> usize {
        self.parts
            .iter()
            .filter(|p| matches!(p, Part::Job(_)))
            .count()
    }

    /// Runs the jobs on `threads` threads (1 = in this thread, in order) and joins the
    /// parts. The first failed job in the plan's order is the error.
    pub fn run(self, threads: usize) -> Result<String> {
        let mut texts: Vec<Option<String>> = Vec::with_capacity(self.parts.len());
        let mut jobs = Vec::new();
        for part in self.parts {
            match part {
                Part::Text(t) => texts.push(Some(t)),
                Part::Job(j) => {
                    jobs.push((texts.len(), j));
                    texts.push(None);
                }
            }
        }
        let slots: Vec<usize> = jobs.iter().map(|(i, _)| *i).collect();
        let results = run_jobs(threads, jobs.into_iter().map(|(_, j)| j).collect());
        for (slot, r) in slots.into_iter().zip(results) {
            texts[slot] = Some(r?);
        }
        Ok(texts
            .into_iter()
            .map(|t| t.expect("every part ran"))
            .collect())
    }
}

impl Default for Plan<'_> {
    fn default() -> Self {
        Self::new()
    }
}

/// Runs independent tasks on `threads` threads (at least 1) from a shared queue, taken in
/// order; returns their results in the tasks' order, whatever order they finished in.
/// With one thread (or one task) they run here, one after the other.
pub fn run_jobs<'a, T: Send>(threads: usize, tasks: Vec<Task<'a, T>>) -> Vec<T> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let threads = threads.max(1).min(tasks.len());
    if threads <= 1 {
        return tasks.into_iter().map(|t| t()).collect();
    }
    let queue: Vec<Mutex<Option<Task<'a, T>>>> =
        tasks.into_iter().map(|t| Mutex::new(Some(t))).collect();
    let results: Vec<Mutex<Option<T>>> = queue.iter().map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(slot) = queue.get(i) else { break };
                    let task = slot.lock().expect("task slot").take().expect("taken once");
                    let r = task();
                    *results[i].lock().expect("result slot") = Some(r);
                }
            });
        }
    });
    results
        .into_iter()
        .map(|r| {
            r.into_inner()
                .expect("result slot")
                .expect("every task ran")
        })
        .collect()
}

/// The number of threads to use by default: what the OS says is available.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Run the whole study on one thread and return the report. `long_s` is the length of the
/// long ground run (900 s = 15 min in the committed report).
pub fn report(long_s: f64) -> Result<String> {
    report_with_threads(long_s, 1)
}

/// [`report`] with its independent cases run on `threads` threads; the same bytes.
pub fn report_with_threads(long_s: f64, threads: usize) -> Result<String> {
    plan(long_s).run(threads)
}

/// The whole study as a [`Plan`].
pub fn plan(long_s: f64) -> Plan<'static> {
    let mut p = Plan::new();
    p.line("# Results: the paper's simulation, reproduced and tested\n");
    p.line(
        "Produced by `cargo run --release -p farc_tools --bin farc_offline -- study --out docs/results.md` \
         (deterministic: rerunning gives the same numbers). Arm: Table 1; trajectory: Table 2 circle; \
         1 kHz control with zero-order hold, RK4 at 1 ms; metrics over t ∈ [2, 10] s unless stated. \
         Controllers: **FARC (bounded)** = Table 2 with ε = 0.1, bounded by construction (box projections, \
         leakage, a noise-sized dead zone; `docs/paper-notes.md`, Eqs. B1–B9); **FARC (learning)** = the learning variant, \
         the nodes' and the CLI's default (composite adaptation, Ŵ kept positive definite, integral action, β·Λ = 2000; Eqs. L1–L14); \
         **FARC (clipped, before #14)** = \
         the previous default (ε = 0.1 and clips); **FARC (as printed)** = Table 2 exactly; **PD + gravity** = the paper's baseline (kp = 250, kd = 25, \
         ground G(q) also in orbit); **PD kp=25000 kd=500** = a plain PD with FARC's effective gains β·Λ and β; \
         **Computed torque (true model)** = τ = W(x)⁻¹(q̈_ref + 100 ė + 2500 e − U(x)) with the plant's own U, W \
         (an ideal bound that reads the plant, not a deployable controller).\n",
    );
    paper_cases_section(&mut p);
    initial_error_section(&mut p);
    noise_section(&mut p);
    long_run_section(&mut p, long_s);
    delay_section(&mut p);
    approximation_section(&mut p);
    robustness_section(&mut p, long_s);
    recovery_section(&mut p);
    gravity_section(&mut p);
    partition_section(&mut p);
    transfer_section(&mut p);
    p
}

/// `row` as a job's text.
fn row_text(label: &str, s: &RunSummary, m: &Metrics) -> String {
    let mut out = String::new();
    row(&mut out, label, s, m);
    out
}

/// Section 1: the paper's cases.
fn paper_cases_section(p: &mut Plan<'_>) {
    p.line("## 1. The paper's cases (start on the reference, no noise, no delay)\n");
    p.line(HEADER);
    for sched in [Schedule::Ground, Schedule::Space] {
        for named in Named::ALL {
            p.job(move || {
                let (s, m) = measure(&Scenario::paper(sched), &named.spec(None), &[(2.0, 10.0)])?;
                Ok(row_text(
                    &format!("{} — {}", named.label(), sched.name()),
                    &s,
                    &m[0],
                ))
            });
        }
    }
    let switch = Schedule::GroundThenSpace { switch_at: 5.0 };
    for named in Named::ALL {
        p.job(move || {
            let (s, m) = measure(
                &Scenario::paper(switch),
                &named.spec(None),
                &[(2.0, 5.0), (5.0, 10.0)],
            )?;
            let mut out = row_text(
                &format!("{} — ground part [2, 5) s of switch at 5 s", named.label()),
                &s,
                &m[0],
            );
            row(
                &mut out,
                &format!("{} — orbit part [5, 10) s after the switch", named.label()),
                &s,
                &m[1],
            );
            Ok(out)
        });
    }
    p.line("");
}

/// Section 2: initial error with a torque limit, and anti-windup.
fn initial_error_section(p: &mut Plan<'_>) {
    p.line("## 2. Start 0.1 rad off the reference on each joint\n");
    p.line(HEADER);
    for sched in [Schedule::Ground, Schedule::Space] {
        for (named, lim) in [
            (Named::Farc, Some(200.0)),
            (Named::FarcPrinted, Some(200.0)),
            (Named::FarcPrinted, None),
            (Named::PdEffective, Some(200.0)),
        ] {
            p.job(move || {
                let mut sc = Scenario::paper(sched);
                sc.initial_error = vec![0.1, 0.1];
                let (s, m) = measure(&sc, &named.spec(lim), &[(2.0, 10.0)])?;
                let lim_s = lim.map_or("no limit".to_string(), |l| format!("|τ| ≤ {l} N·m"));
                Ok(row_text(
                    &format!("{}, {lim_s} — {}", named.label(), sched.name()),
                    &s,
                    &m[0],
                ))
            });
        }
    }
    p.line("");

    p.line(
        "Anti-windup (`freeze_when_saturated`, default on): the same start with tighter limits.\n",
    );
    p.line(
        "| limit (N·m) | model | freeze | task RMS (mm) | task max (mm) | max adaptive estimate |\n|---|---|---|---|---|---|",
    );
    for lim in [200.0, 50.0] {
        for sched in [Schedule::Ground, Schedule::Space] {
            for freeze in [false, true] {
                p.job(move || {
                    let mut p = FarcParams::paper(2);
                    p.torque_limit = vec![lim; 2];
                    p.robustness.freeze_when_saturated = freeze;
                    let mut sc = Scenario::paper(sched);
                    sc.initial_error = vec![0.1, 0.1];
                    let (s, m) = measure(&sc, &ControllerSpec::Farc(Box::new(p)), &[(2.0, 10.0)])?;
                    Ok(format!(
                        "| {lim} | {} | {freeze} | {} | {} | {:.2} |\n",
                        sched.name(),
                        mm(m[0].task_rms),
                        mm(m[0].task_max),
                        s.adaptive_max
                    ))
                });
            }
        }
    }
    p.line("");
}

/// The study's measurement noise with `seed`.
fn study_noise(seed: u64) -> Option<Noise> {
    Some(Noise {
        q_std: 1e-4,
        qd_std: 1e-3,
        seed,
    })
}

/// Section 3: measurement noise.
fn noise_section(p: &mut Plan<'_>) {
    p.line("## 3. Measurement noise (σ_q = 1e-4 rad, σ_q̇ = 1e-3 rad/s), 60 s, five seeds\n");
    p.line(
        "| case | seed | task RMS [2, 60] s (mm) | task max (mm) | peak τ1 / τ2 (N·m) | max adaptive estimate | run |\n|---|---|---|---|---|---|---|",
    );
    for sched in [Schedule::Ground, Schedule::Space] {
        for named in [Named::Farc, Named::FarcPrinted] {
            for seed in 0..5 {
                p.job(move || {
                    let mut sc = Scenario::paper(sched);
                    sc.duration = 60.0;
                    sc.noise = study_noise(seed);
                    let (s, m) = measure(&sc, &named.spec(None), &[(2.0, 60.0)])?;
                    Ok(format!(
                        "| {} — {} | {seed} | {} | {} | {:.1} / {:.1} | {:.3} | {} |\n",
                        named.label(),
                        sched.name(),
                        mm(m[0].task_rms),
                        mm(m[0].task_max),
                        s.tau_peak[0],
                        s.tau_peak[1],
                        s.adaptive_max,
                        verdict(&s)
                    ))
                });
            }
        }
    }
    p.line("");
}

/// Section 4: the long ground run.
fn long_run_section(p: &mut Plan<'_>, long_s: f64) {
    let minutes = long_s / 60.0;
    p.line(&format!("## 4. A {minutes:.0}-minute ground run\n"));
    p.line(
        "| case | task RMS [2, T] (mm) | task max [2, T] (mm) | task max, last minute (mm) | peak τ1 / τ2 (N·m) | min δ | first t with δ ≤ 0 | max adaptive estimate | run |\n|---|---|---|---|---|---|---|---|---|",
    );
    for named in [Named::Farc, Named::FarcPrinted] {
        p.job(move || {
            let mut sc = Scenario::paper(Schedule::Ground);
            sc.duration = long_s;
            let (s, m) = measure(
                &sc,
                &named.spec(None),
                &[(2.0, long_s), (long_s - 60.0, long_s)],
            )?;
            Ok(format!(
                "| {} | {} | {} | {} | {:.1} / {:.1} | {:.4} | {} | {:.3} | {} |\n",
                named.label(),
                mm(m[0].task_rms),
                mm(m[0].task_max),
                mm(m[1].task_max),
                s.tau_peak[0],
                s.tau_peak[1],
                s.delta_min,
                s.delta_nonpositive_at
                    .map_or("never".into(), |t| format!("{t:.1} s")),
                s.adaptive_max,
                verdict(&s)
            ))
        });
    }
    p.line("");
}

/// Section 5: delay margins.
fn delay_section(p: &mut Plan<'_>) {
    p.line("## 5. Transport delay: the largest whole-period delay each controller survives\n");
    p.line(
        "Delay d = number of 1 ms periods between measurement and use. Survives = no divergence in 10 s and task RMS < 10 mm.\n",
    );
    p.line(
        "| controller | ground: largest d (ms) | task RMS there (mm) | orbit: largest d (ms) | task RMS there (mm) |\n|---|---|---|---|---|",
    );
    let f = |d: Option<usize>| d.map_or("none".into(), |d: usize| d.to_string());
    for named in Named::ALL {
        p.text(format!("| {} | ", named.label()));
        p.job(move || {
            let (dg, rg) = delay_margin(named, Schedule::Ground, 15)?;
            Ok(format!("{} | {} | ", f(dg), mm(rg)))
        });
        p.job(move || {
            let (ds, rs) = delay_margin(named, Schedule::Space, 15)?;
            Ok(format!("{} | {} |\n", f(ds), mm(rs)))
        });
    }
    p.line("");
}

/// Section 6: what the approximator learns, and what carries the tracking.
fn approximation_section(p: &mut Plan<'_>) {
    p.line("## 6. Does the fuzzy approximator learn? What carries the tracking?\n");
    p.line(
        "RMS over the 10 s run of the estimation errors against the plant's true U(x) and W(x) (ground: W = M⁻¹; orbit: \
         the arm block of M_s⁻¹). A relative error near 1 means the estimate explains nothing.\n",
    );
    p.line(
        "| controller — model | RMS ‖U‖ (rad/s²) | RMS ‖Û − U‖ | relative | RMS ‖W‖_F | RMS ‖Ŵ‖_F | RMS ‖Ŵ − W‖_F | relative |\n|---|---|---|---|---|---|---|---|",
    );
    for sched in [Schedule::Ground, Schedule::Space] {
        for named in [Named::Farc, Named::FarcPrinted] {
            p.job(move || {
                let mut sc = Scenario::paper(sched);
                sc.analyze_approximation = true;
                let (s, _) = measure(&sc, &named.spec(None), &[])?;
                let a = s.approx.unwrap_or_default();
                Ok(format!(
                    "| {} — {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2e} | {:.3} | {:.3} |\n",
                    named.label(),
                    sched.name(),
                    a.u_rms,
                    a.u_err_rms,
                    a.u_err_rms / a.u_rms,
                    a.w_rms,
                    a.w_hat_rms,
                    a.w_err_rms,
                    a.w_err_rms / a.w_rms
                ))
            });
        }
    }
    p.line("");
    p.line("### Ablation: what each term of the law contributes (task RMS over [2, 10] s, mm)\n");
    p.line(
        "| variant | ground | orbit | ground, 2 ms delay | orbit, 2 ms delay |\n|---|---|---|---|---|",
    );
    let variants: Vec<(&str, ControllerSpec)> = vec![
        ("FARC as printed (Table 2)", Named::FarcPrinted.spec(None)),
        ("… without τ_r (η0 = 0: robust gains stay 0)", {
            let mut p = FarcParams::paper_as_printed(2);
            p.eta0 = 0.0;
            ControllerSpec::Farc(Box::new(p))
        }),
        ("… without Û (λ_u = 0)", {
            let mut p = FarcParams::paper_as_printed(2);
            p.lambda_u = 0.0;
            ControllerSpec::Farc(Box::new(p))
        }),
        ("… without τ_r and Û", {
            let mut p = FarcParams::paper_as_printed(2);
            p.lambda_u = 0.0;
            p.eta0 = 0.0;
            ControllerSpec::Farc(Box::new(p))
        }),
        ("… with ε = 0.1 only", {
            let mut p = FarcParams::paper_as_printed(2);
            p.epsilon = 0.1;
            ControllerSpec::Farc(Box::new(p))
        }),
        ("FARC (bounded)", Named::Farc.spec(None)),
        (
            "PD kp = β·Λ = 25000, kd = β = 500, no model",
            Named::PdEffective.spec(None),
        ),
    ];
    for (label, spec) in variants {
        p.text(format!("| {label} | "));
        let cases = [
            (Schedule::Ground, 0),
            (Schedule::Space, 0),
            (Schedule::Ground, 2),
            (Schedule::Space, 2),
        ];
        for (k, (sched, d)) in cases.into_iter().enumerate() {
            let spec = spec.clone();
            p.job(move || {
                let mut sc = Scenario::paper(sched);
                sc.delay_periods = d;
                let (s, m) = measure(&sc, &spec, &[(2.0, 10.0)])?;
                let cell = if s.diverged.is_some() {
                    "diverged".to_string()
                } else {
                    mm(m[0].task_rms)
                };
                Ok(if k + 1 < cases.len() {
                    format!("{cell} | ")
                } else {
                    format!("{cell} |\n")
                })
            });
        }
    }
    p.line("");
}

/// Section 7: which robustness change buys what.
fn robustness_section(p: &mut Plan<'_>, long_s: f64) {
    p.line("## 7. Robustness ablation: each departure from the printed law on its own\n");
    p.line(
        "Noise: σ_q = 1e-4 rad, σ_q̇ = 1e-3 rad/s, 60 s on the ground, seeds 0–4 (failed = diverged or peak |τ| > 1 kN·m). \
         Long run: the ground run of section 4. Delay: largest survived delay as in section 5.\n",
    );
    p.line(
        "| variant | noise seeds failed | long run: first δ ≤ 0 | long run: peak τ1 / τ2 (N·m) | delay ground / orbit (ms) | task RMS ground / orbit (mm) |\n|---|---|---|---|---|---|",
    );
    let printed = FarcParams::paper_as_printed(2);
    let with = |f: &dyn Fn(&mut FarcParams)| {
        let mut p = printed.clone();
        f(&mut p);
        p
    };
    // The departures of the previous (clipped) default, one at a time.
    let robust = farc_controller::Robustness::clipped();
    let ablations: Vec<(&str, FarcParams)> = vec![
        ("as printed", printed.clone()),
        ("ε = 0.1", with(&|p| p.epsilon = 0.1)),
        (
            "δ ≥ 1e-3",
            with(&|p| p.robustness.delta_min = robust.delta_min),
        ),
        (
            "ε̂ ≤ 10",
            with(&|p| p.robustness.eps_hat_max = robust.eps_hat_max),
        ),
        (
            "‖θ‖ ≤ 1e3",
            with(&|p| p.robustness.theta_max = robust.theta_max),
        ),
        (
            "ε = 0.1, δ ≥ 1e-3",
            with(&|p| {
                p.epsilon = 0.1;
                p.robustness.delta_min = robust.delta_min;
            }),
        ),
        (
            "clipped default before #14 (all of them)",
            FarcParams {
                robustness: robust.clone(),
                ..FarcParams::paper(2)
            },
        ),
        ("bounded (Eqs. B3–B8)", FarcParams::paper(2)),
    ];
    for (label, params) in ablations {
        let spec = ControllerSpec::Farc(Box::new(params));
        p.text(format!("| {label} | "));
        let s1 = spec.clone();
        p.job(move || {
            let mut failed = 0;
            for seed in 0..5 {
                let mut sc = Scenario::paper(Schedule::Ground);
                sc.duration = 60.0;
                sc.noise = study_noise(seed);
                let (s, _) = measure(&sc, &s1, &[])?;
                if s.diverged.is_some() || s.tau_peak.iter().any(|t| *t > 1e3) {
                    failed += 1;
                }
            }
            Ok(format!("{failed} / 5 | "))
        });
        let s2 = spec.clone();
        p.job(move || {
            let mut sc = Scenario::paper(Schedule::Ground);
            sc.duration = long_s;
            let (long, _) = measure(&sc, &s2, &[])?;
            Ok(format!(
                "{} | {:.1} / {:.1} | ",
                long.delta_nonpositive_at
                    .map_or("never".into(), |t| format!("{t:.1} s")),
                long.tau_peak[0],
                long.tau_peak[1],
            ))
        });
        let margin = |sched: Schedule, spec: &ControllerSpec| -> Result<String> {
            let mut best = "none".to_string();
            for d in 0..=8 {
                let mut sc = Scenario::paper(sched);
                sc.delay_periods = d;
                let (s, m) = measure(&sc, spec, &[(2.0, 10.0)])?;
                if s.diverged.is_some() || m[0].task_rms.is_nan() || m[0].task_rms >= 0.01 {
                    break;
                }
                best = d.to_string();
            }
            Ok(best)
        };
        let s3 = spec.clone();
        p.job(move || {
            Ok(format!(
                "{} / {} | ",
                margin(Schedule::Ground, &s3)?,
                margin(Schedule::Space, &s3)?
            ))
        });
        p.job(move || {
            let (_, mg) = measure(&Scenario::paper(Schedule::Ground), &spec, &[(2.0, 10.0)])?;
            let (_, ms) = measure(&Scenario::paper(Schedule::Space), &spec, &[(2.0, 10.0)])?;
            Ok(format!(
                "{} / {} |\n",
                mm(mg[0].task_rms),
                mm(ms[0].task_rms)
            ))
        });
    }
    p.line("");
}

/// Section 12: trajectories the parameters were not chosen for.
fn transfer_section(p: &mut Plan<'_>) {
    p.line(
        "## 12. Other trajectories (same parameters; 10 s, start on the reference, task RMS over [2, 10] s, mm)\n\n\
         Figure-eight: a 1:2 Lissajous figure in joint space, q1 = −1.0 + 0.5 sin t, q2 = 1.8 + 0.4 sin 2t \
         [rad] (q̇2 up to 0.8 rad/s). Waypoints: a C¹ cubic spline through \
         q = (−0.96, 1.92), (−0.3, 1.2), (0.4, 1.6), (−0.5, 2.4), (−1.4, 1.0), (−0.96, 1.92) rad at \
         t = 0, 2, …, 10 s (sweeps q1 over 1.8 rad and q2 over 1.4 rad, outside the circle's range).\n\n\
         | trajectory — model | FARC (bounded) | peak τ1 / τ2 (N·m) | FARC (as printed) | PD kp=25000 kd=500 | PD + gravity (paper) | Computed torque (true model) |\n\
         |---|---|---|---|---|---|---|",
    );
    let (eight, waypoints) = (
        closed_loop::cases::figure_eight(),
        closed_loop::cases::waypoints(),
    );
    for (name, tr) in [("figure-eight", eight), ("waypoints", waypoints)] {
        for sched in [Schedule::Ground, Schedule::Space] {
            let tr = tr.clone();
            p.job(move || transfer_row(name, tr, sched));
        }
    }
    p.line("");
}

/// One row of section 12.
fn transfer_row(name: &str, tr: TrajectoryConfig, sched: Schedule) -> Result<String> {
    let mut sc = Scenario::paper(sched);
    sc.trajectory = tr;
    let mut cells = Vec::new();
    let mut peak = String::new();
    for named in [
        Named::Farc,
        Named::FarcPrinted,
        Named::PdEffective,
        Named::Pd,
        Named::ComputedTorque,
    ] {
        let (s, m) = measure(&sc, &named.spec(None), &[(2.0, 10.0)])?;
        cells.push(if s.diverged.is_some() {
            "diverged".to_string()
        } else {
            mm(m[0].task_rms)
        });
        if named == Named::Farc {
            peak = format!("{:.1} / {:.1}", s.tau_peak[0], s.tau_peak[1]);
        }
    }
    Ok(format!(
        "| {name} — {} | {} | {peak} | {} |\n",
        sched.name(),
        cells[0],
        cells[1..].join(" | ")
    ))
}

/// Section 11: how well can a fuzzy basis represent the true U(x), W(x) along the circle
/// at all? Best least-squares fit of its consequents (what an ideal adaptation could reach),
/// as a relative RMS residual, for Table 2's partition and for partitions fitted to the
/// circle's range of q (q1 in [-1.55, -0.76], q2 in [1.91, 2.58] rad, |qd| < 0.6 rad/s).
fn partition_section(p: &mut Plan<'_>) {
    p.job(|| {
        let mut out = String::new();
        partition_text(&mut out)?;
        Ok(out)
    });
}

/// Section 11's text (one job: no closed loop, a few least-squares fits).
fn partition_text(out: &mut String) -> Result<()> {
    use farc_controller::trajectory::{RefSample, Trajectory};
    use farc_controller::{FuzzyBasis, FuzzyConfig, GaussianSet};
    use nalgebra::DMatrix;
    use plant_sim::{ArmParams, Mode, Plant};
    let _ = writeln!(
        out,
        "## 11. Can the fuzzy basis represent U and W on the circle? (best least-squares fit)\n\n\
         The true U(x), W(x) of Eq. (8) sampled every 10 ms over one period of the Table 2 circle \
         (4 s), fitted by least squares on each basis, keeping only the directions of the regressor ξ whose \
         singular value is above 1e-3 of the largest (the others are excited a million times less and a \
         gradient adaptation does not learn them in any useful time; without this cut, 400 samples of a closed \
         curve are interpolated to round-off by any of these bases, with huge coefficients). Relative RMS \
         residual = RMS ‖fit − truth‖ / RMS ‖truth‖ (W: Frobenius).\n\n\
         | basis | rules | directions kept (ground) | ground U | ground W | orbit U | orbit W |\n|---|---|---|---|---|---|---|"
    );
    let sets = |lo: f64, hi: f64, k: usize| -> Vec<GaussianSet> {
        let step = (hi - lo) / (k - 1) as f64;
        (0..k)
            .map(|i| GaussianSet {
                centre: lo + step * i as f64,
                width: step,
            })
            .collect()
    };
    let bases: Vec<(&str, FuzzyConfig)> = vec![
        (
            "Table 2: 3 sets (−4, 0, 4; width 2) on q1, q2, q̇1, q̇2",
            FuzzyConfig::paper(2),
        ),
        (
            "5 sets on q1 ∈ [−1.6, −0.7] and on q2 ∈ [1.9, 2.6]",
            FuzzyConfig {
                inputs: vec![0, 1],
                sets: vec![sets(-1.6, -0.7, 5), sets(1.9, 2.6, 5)],
            },
        ),
        (
            "5 × 5 on q as above, × 3 sets on q̇1, q̇2 ∈ [−0.6, 0.6]",
            FuzzyConfig {
                inputs: vec![0, 1, 2, 3],
                sets: vec![
                    sets(-1.6, -0.7, 5),
                    sets(1.9, 2.6, 5),
                    sets(-0.6, 0.6, 3),
                    sets(-0.6, 0.6, 3),
                ],
            },
        ),
    ];
    let tr = TrajectoryConfig::default();
    let mut r = RefSample::zeros(2);
    for (label, cfg) in bases {
        let mut basis = FuzzyBasis::new(cfg);
        let m = basis.rules();
        let mut cells = Vec::new();
        let mut ranks = Vec::new();
        for mode in [Mode::Ground, Mode::Space] {
            let mut plant = Plant::new(ArmParams::paper(), mode)?;
            let k = 400;
            let mut xi = DMatrix::zeros(k, m);
            let mut u = DMatrix::zeros(k, 2);
            let mut w = DMatrix::zeros(k, 4);
            let (mut ui, mut wi) = (vec![0.0; 2], DMatrix::zeros(2, 2));
            for s in 0..k {
                tr.sample(s as f64 * 0.01, &mut r);
                plant.reset(&r.q, &r.qd)?;
                plant.true_u_w(&mut ui, &mut wi)?;
                let x = [r.q[0], r.q[1], r.qd[0], r.qd[1]];
                for (j, v) in basis.evaluate(&x).iter().enumerate() {
                    xi[(s, j)] = *v;
                }
                u[(s, 0)] = ui[0];
                u[(s, 1)] = ui[1];
                for a in 0..4 {
                    w[(s, a)] = wi[(a / 2, a % 2)];
                }
            }
            let svd = xi.clone().svd(true, true);
            let smax = svd.singular_values.max();
            let tol = 1e-3 * smax;
            let kept = svd.singular_values.iter().filter(|v| **v > tol).count();
            if mode == Mode::Ground {
                ranks.push(kept);
            }
            for target in [&u, &w] {
                let theta = svd
                    .solve(target, tol)
                    .map_err(|e| anyhow::anyhow!("least squares: {e}"))?;
                let resid = &xi * theta - target;
                let rel = resid.norm() / target.norm();
                cells.push(format!("{rel:.3}"));
            }
        }
        let _ = writeln!(
            out,
            "| {label} | {m} | {} | {} | {} | {} | {} |",
            ranks[0], cells[0], cells[1], cells[2], cells[3]
        );
    }
    let _ = writeln!(out);
    Ok(())
}

/// Section 9: other gravities on the ground model; the paper's PD with the arm's gravity
/// term (`Named::spec_for`) and with Earth's.
fn gravity_section(p: &mut Plan<'_>) {
    p.line(
        "## 9. Other gravities and a heavier arm (the paper's 10 s case)\n\n\
         Ground model, Table 1 arm, other gravities:\n\n\
         | gravity (m/s²) | FARC (bounded) task RMS (mm) | peak τ1 / τ2 (N·m) | PD + the arm's gravity term (mm) | \
         PD + Earth's gravity term (mm) |\n|---|---|---|---|---|",
    );
    for (name, g) in [("Earth", 9.81), ("Mars", 3.71), ("Moon", 1.62)] {
        p.job(move || {
            let mut sc = Scenario::paper(Schedule::Ground);
            sc.arm.gravity = [0.0, -g];
            let (s, m) = measure(&sc, &Named::Farc.spec(None), &[(2.0, 10.0)])?;
            let (_, pd) = measure(&sc, &Named::Pd.spec_for(None, &sc.arm), &[(2.0, 10.0)])?;
            let (_, pd_earth) = measure(&sc, &Named::Pd.spec(None), &[(2.0, 10.0)])?;
            Ok(format!(
                "| {name} {g} | {} | {:.1} / {:.1} | {} | {} |\n",
                mm(m[0].task_rms),
                s.tau_peak[0],
                s.tau_peak[1],
                mm(pd[0].task_rms),
                mm(pd_earth[0].task_rms)
            ))
        });
    }
    p.line(
        "\nA second link 50 % heavier (mass 3 → 4.5 kg, inertia 0.25 → 0.375 kg·m²), same controllers and \
         parameters (FARC is model-free; the PD's gravity term is the arm's):\n\n\
         | model | FARC (bounded) task RMS (mm) | peak τ1 / τ2 (N·m) | PD + the arm's gravity term (mm) | \
         Table 1 arm, FARC (mm) |\n|---|---|---|---|---|",
    );
    for sched in [Schedule::Ground, Schedule::Space] {
        p.job(move || {
            let mut sc = Scenario::paper(sched);
            sc.arm.links[1].mass *= 1.5;
            sc.arm.links[1].inertia *= 1.5;
            let (s, m) = measure(&sc, &Named::Farc.spec(None), &[(2.0, 10.0)])?;
            let (_, pd) = measure(&sc, &Named::Pd.spec_for(None, &sc.arm), &[(2.0, 10.0)])?;
            let (_, base) = measure(
                &Scenario::paper(sched),
                &Named::Farc.spec(None),
                &[(2.0, 10.0)],
            )?;
            Ok(format!(
                "| {} | {} | {:.1} / {:.1} | {} | {} |\n",
                sched.name(),
                mm(m[0].task_rms),
                s.tau_peak[0],
                s.tau_peak[1],
                mm(pd[0].task_rms),
                mm(base[0].task_rms)
            ))
        });
    }
    p.line("");
}

/// Section 8: the disturbances of the live loop, injected offline.
fn recovery_section(p: &mut Plan<'_>) {
    p.line(
        "## 8. Recovery from what the live loop meets\n\n\
         Injected at t_d = 21.3 s (a moving start: at 0 s, from q = [0, 1] rad, q̇ = [2, −2] rad/s), \
         study noise (seed 1), |τ| ≤ 200 N·m. After = [t_d + 2, t_d + 6] s. Gap: no new state for 50 ms \
         from t_d (the controller holds the torque of its last step: paper-notes L11); garbage: 20 ms of q uniform in ±π rad, q̇ in ±20 rad/s; \
         restart: a fresh controller whose trajectory starts again (as a restarted node). Tested: \
         `closed_loop/tests/bounded.rs`.\n\n\
         | controller | model | disturbance | at limit in [t_d, t_d + 2] (%) | at limit after (%) | \
         task RMS after (mm) | undisturbed (mm) | min δ after | max ε̂ after | max θ_w after | run |\n\
         |---|---|---|---|---|---|---|---|---|---|---|",
    );
    for named in [Named::Farc, Named::FarcClipped] {
        for sched in [Schedule::Ground, Schedule::Space] {
            for what in DisturbanceCase::ALL {
                p.job(move || recovery_row(named, sched, what));
            }
        }
    }
    p.line("");
}

/// One row of section 8.
fn recovery_row(named: Named, sched: Schedule, what: DisturbanceCase) -> Result<String> {
    use closed_loop::runner::{Row, run_with};
    struct W {
        from: f64,
        to: f64,
        sat: usize,
        n: usize,
        sq: f64,
        delta: f64,
        eps: f64,
        thw: f64,
    }
    impl W {
        fn new(from: f64, to: f64) -> Self {
            W {
                from,
                to,
                sat: 0,
                n: 0,
                sq: 0.0,
                delta: f64::INFINITY,
                eps: 0.0,
                thw: 0.0,
            }
        }
        fn add(&mut self, r: &Row) {
            if r.t < self.from - 1e-9 || r.t >= self.to - 1e-9 {
                return;
            }
            self.n += 1;
            self.sq += r.task_error().powi(2);
            if r.tau.iter().any(|t| t.abs() >= 200.0 - 1e-9) {
                self.sat += 1;
            }
            self.delta = self.delta.min(r.adaptive.delta);
            self.eps = self.eps.max(r.adaptive.eps_hat_max);
            self.thw = self.thw.max(r.adaptive.theta_w_max);
        }
        fn pct(&self) -> f64 {
            100.0 * self.sat as f64 / self.n.max(1) as f64
        }
        fn rms(&self) -> f64 {
            (self.sq / self.n.max(1) as f64).sqrt()
        }
    }
    let t_d = 21.3;
    let mut sc = Scenario::paper(sched);
    sc.duration = t_d + 6.0;
    sc.noise = Some(Noise {
        q_std: 1e-4,
        qd_std: 1e-3,
        seed: 1,
    });
    let clean = sc.clone();
    let from = what.apply(&mut sc, t_d);
    let spec = named.spec(Some(200.0));
    let mut during = W::new(from, from + 2.0);
    let mut after = W::new(from + 2.0, from + 6.0);
    let s = run_with(&sc, &spec, |r| {
        during.add(r);
        after.add(r);
    })?;
    let mut base = W::new(from + 2.0, from + 6.0);
    run_with(&clean, &spec, |r| base.add(r))?;
    Ok(format!(
        "| {} | {} | {} | {:.1} | {:.2} | {} | {} | {:.4} | {:.3} | {:.2} | {} |\n",
        named.label(),
        sched.name(),
        what.name(),
        during.pct(),
        after.pct(),
        mm(after.rms()),
        mm(base.rms()),
        after.delta,
        after.eps,
        after.thw,
        verdict(&s)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The results come back in the tasks' order, not the order they finished in: task 0
    /// cannot finish before task 1 has (it waits for task 1's message), so on two threads
    /// they finish out of order; every task runs exactly once.
    #[test]
    fn run_jobs_returns_results_in_task_order_whatever_order_they_finish_in() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        use std::sync::mpsc;
        let (tx, rx) = mpsc::channel::<()>();
        let rx = std::sync::Mutex::new(rx);
        let finished = std::sync::Mutex::new(Vec::new());
        let runs = AtomicUsize::new(0);
        let mut tasks: Vec<Task<'_, usize>> = Vec::new();
        let (rx, finished, runs) = (&rx, &finished, &runs);
        tasks.push(Box::new(move || {
            rx.lock().unwrap().recv().unwrap();
            runs.fetch_add(1, Ordering::SeqCst);
            finished.lock().unwrap().push(0);
            0
        }));
        tasks.push(Box::new(move || {
            runs.fetch_add(1, Ordering::SeqCst);
            finished.lock().unwrap().push(1);
            tx.send(()).unwrap();
            1
        }));
        for k in 2..20 {
            tasks.push(Box::new(move || {
                runs.fetch_add(1, Ordering::SeqCst);
                k * 10
            }));
        }
        let out = run_jobs(2, tasks);
        let expected: Vec<usize> = [0, 1].into_iter().chain((2..20).map(|k| k * 10)).collect();
        assert_eq!(out, expected);
        assert_eq!(runs.load(Ordering::SeqCst), 20);
        assert_eq!(
            *finished.lock().unwrap(),
            vec![1, 0],
            "task 1 finished first"
        );
        // More threads than tasks, and one thread, give the same.
        let same = |threads| {
            run_jobs(
                threads,
                (0..5)
                    .map(|k| Box::new(move || k) as Task<'_, i32>)
                    .collect(),
            )
        };
        assert_eq!(same(8), vec![0, 1, 2, 3, 4]);
        assert_eq!(same(1), vec![0, 1, 2, 3, 4]);
    }

    /// A plan's text is its parts in the order they were added, whatever the threads; the
    /// first failing job in that order is the error.
    #[test]
    fn a_plan_joins_its_parts_in_order_and_reports_the_first_failure() {
        let plan = |fail: bool| {
            let mut p = Plan::new();
            p.line("# title");
            for k in 0..6 {
                p.text(format!("| {k} | "));
                p.job(move || {
                    if fail && (k == 2 || k == 4) {
                        anyhow::bail!("job {k} failed");
                    }
                    Ok(format!("{} |\n", k * k))
                });
            }
            p
        };
        assert_eq!(plan(false).jobs(), 6);
        let text = "# title\n| 0 | 0 |\n| 1 | 1 |\n| 2 | 4 |\n| 3 | 9 |\n| 4 | 16 |\n| 5 | 25 |\n";
        for threads in [1, 2, 4] {
            assert_eq!(plan(false).run(threads).unwrap(), text);
            let err = plan(true).run(threads).unwrap_err();
            assert_eq!(err.to_string(), "job 2 failed");
        }
    }

    /// Study sections run on several threads give the bytes the sequential run gives (a
    /// subset of the study: sections 1, 9 and 12, 30 jobs of real closed-loop runs; the
    /// whole study was compared by hand, docs/benchmarks/2026-12-18-study-on-all-cores.md).
    #[test]
    fn study_sections_on_several_threads_are_byte_identical_to_the_sequential_run() {
        let plan = || {
            let mut p = Plan::new();
            paper_cases_section(&mut p);
            gravity_section(&mut p);
            transfer_section(&mut p);
            p
        };
        // Section 1: 3 models x every named controller; 9: 5 rows; 12: 4.
        assert_eq!(plan().jobs(), 3 * Named::ALL.len() + 5 + 4);
        let sequential = plan().run(1).unwrap();
        assert!(
            sequential.contains("| FARC (bounded) — ground | 1.2547 |"),
            "{sequential}"
        );
        assert!(
            sequential.contains("| figure-eight — space |"),
            "{sequential}"
        );
        for threads in [2, 3] {
            assert_eq!(
                plan().run(threads).unwrap(),
                sequential,
                "{threads} threads"
            );
        }
    }

    #[test]
    fn rerunning_the_study_keeps_the_marked_sections_and_replaces_the_rest() {
        let old =
            format!("# old study\nstale numbers\n{KEPT_MARKER} soak -->\n## 10. soak\nkept\n");
        let new = keep_marked_sections("# new study\nfresh\n".into(), &old);
        assert_eq!(
            new,
            format!("# new study\nfresh\n{KEPT_MARKER} soak -->\n## 10. soak\nkept\n")
        );
        // Without a marker the old file is dropped.
        assert_eq!(keep_marked_sections("x\n".into(), "old\n"), "x\n");
    }
}
