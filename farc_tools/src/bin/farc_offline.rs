//! `farc_offline`: the paper's closed loop, offline.
//!
//! - `farc_offline paper --out out/paper`: the paper's Section 5 (FARC and PD, ground,
//!   orbit, ground-then-orbit), CSV time series, Figs. 3–7 as PNG, a summary table.
//! - `farc_offline run ...`: one scenario with one controller, any options.
//! - `farc_offline study --out docs/results.md`: every measured case, as Markdown.
//!
//! The options' doc comments are the `--help` text first: units are written `[s]`, as a
//! user reads them, not escaped for rustdoc (whose escapes clap would print), so the
//! bracketed units are not intra-doc links here.
#![allow(rustdoc::broken_intra_doc_links)]

use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use closed_loop::cases::Named;
use closed_loop::runner::{
    ControllerSpec, DecimatedRows, Noise, Row, RunSummary, Scenario, Schedule, run_with,
};
use closed_loop::{Metrics, MetricsAcc};
use farc_tools::bag::BagRecorder;
use farc_tools::csv::CsvWriter;
use farc_tools::plots;
use farc_tools::study::{Task, default_threads, run_jobs};
use indicatif::{ProgressBar, ProgressStyle};
use plant_sim::ArmParams;

/// `> 0` and finite (a time, a rate, a window).
fn positive(v: &str) -> Result<f64, String> {
    let x: f64 = v.parse().map_err(|e| format!("{e}"))?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(format!("must be a finite number > 0, got {v}"))
    }
}

/// `>= 0` and finite (a noise standard deviation).
fn non_negative(v: &str) -> Result<f64, String> {
    let x: f64 = v.parse().map_err(|e| format!("{e}"))?;
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(format!("must be a finite number >= 0, got {v}"))
    }
}

/// A torque limit [N m]: `> 0`, or `0` for none (as the controller node's `torque_limit`).
fn torque_limit(v: &str) -> Result<f64, String> {
    match non_negative(v)? {
        0.0 => Ok(f64::INFINITY),
        x => Ok(x),
    }
}

/// A usage error found after parsing (options that contradict each other): clap's format
/// and exit code 2, as for every other usage error. A run that fails exits 1.
fn usage_error(msg: impl std::fmt::Display) -> ! {
    use clap::CommandFactory;
    Cli::command()
        .error(clap::error::ErrorKind::ArgumentConflict, msg)
        .exit()
}

#[derive(Parser)]
#[command(
    name = "farc_offline",
    version,
    about = "Offline closed loop of the FARC space-manipulator paper",
    after_help = "Exit status: 0 done, 1 a run or an output failed, 2 a usage error."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// No progress bar.
    #[arg(long, global = true)]
    quiet: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Model {
    Ground,
    Space,
    /// Ground until --switch-at, then free-floating.
    Switch,
    /// Ground and orbit alternating every --period seconds (`soak` only).
    Alternate,
}

#[derive(Subcommand)]
enum Command {
    /// The paper's Section 5: FARC against PD on the ground, in orbit and through the switch.
    Paper {
        /// Output folder for CSV files and figures.
        #[arg(long, default_value = "out/paper")]
        out: PathBuf,
    },
    /// One scenario with one controller.
    Run {
        #[arg(long, value_enum, default_value = "ground")]
        model: Model,
        /// Switch time for `--model switch` [s], before `--duration`.
        #[arg(long, default_value_t = 5.0, value_parser = positive, allow_hyphen_values = true)]
        switch_at: f64,
        #[arg(long, value_enum, default_value = "farc-learning")]
        controller: Named,
        /// Simulated time [s].
        #[arg(long, default_value_t = 10.0, value_parser = positive, allow_hyphen_values = true)]
        duration: f64,
        /// Control rate [Hz].
        #[arg(long, default_value_t = 1000.0, value_parser = positive, allow_hyphen_values = true)]
        rate: f64,
        /// RK4 sub-steps per control period.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        substeps: u32,
        /// Initial joint error [rad], one value per joint, comma separated (e.g.
        /// `0.1,-0.05`). Without it the arm starts on the reference.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        initial_error: Vec<f64>,
        /// Noise std on measured q [rad] (0 = none).
        #[arg(long, default_value_t = 0.0, value_parser = non_negative, allow_hyphen_values = true)]
        noise_q: f64,
        /// Noise std on measured qd [rad/s] (0 = none).
        #[arg(long, default_value_t = 0.0, value_parser = non_negative, allow_hyphen_values = true)]
        noise_qd: f64,
        /// Seed of the measurement noise (`--noise-q`, `--noise-qd`): the same seed gives
        /// the same run.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Transport delay in whole control periods.
        #[arg(long, default_value_t = 0)]
        delay: usize,
        /// Per-joint torque limit [N m]; 0 = no limit (as the controller node's
        /// `torque_limit`). Default: none.
        #[arg(long, value_parser = torque_limit, allow_hyphen_values = true)]
        torque_limit: Option<f64>,
        /// Arm parameters (TOML, see plant_sim/config/paper_arm.toml). Default: Table 1.
        /// Any number of links (e.g. plant_sim/config/three_link_arm.toml): the controllers
        /// are sized for it (FARC: the paper's parameters on every joint, 3^(2n) fuzzy
        /// rules), and an arm of n != 2 joints tracks a joint-space sinusoid instead of the
        /// Table 2 circle (whose inverse kinematics is two-link): joints 1 and 2 as the
        /// study's figure-eight (q1 = -1.0 + 0.5 sin t, q2 = 1.8 + 0.4 sin 2t), each further
        /// joint i q_i = -0.8 + 0.3 sin(1.5 t + 0.5 i) [rad].
        #[arg(long)]
        arm: Option<PathBuf>,
        /// CSV output file (written row by row as the run goes: memory does not grow with
        /// the duration).
        #[arg(long, default_value = "out/run.csv")]
        csv: PathBuf,
        /// Also write a tracking figure next to the CSV. It is drawn from an evenly spaced
        /// copy of at most 20 000 rows (every row up to 20 s at 1 kHz; for longer runs every
        /// 2nd, 4th, ... row), so memory stays flat with it too.
        #[arg(long)]
        plot: bool,
        /// Also write the run as a rosbag2 MCAP bag into this (new) directory, with the
        /// topics and rates of a live run (analyse it with `farc_bag`), streamed as the run
        /// goes.
        #[arg(long)]
        bag: Option<PathBuf>,
    },
    /// Long runs with noise: per window the tracking, the peak torque, the time at the
    /// torque limit and every adaptive norm (a Markdown table per seed; rows are streamed,
    /// memory does not grow with the duration). Seeds run in parallel (--jobs), printed in
    /// the order given.
    Soak {
        #[arg(long, value_enum, default_value = "farc-learning")]
        controller: Named,
        #[arg(long, value_enum, default_value = "ground")]
        model: Model,
        /// Period of `--model alternate` [s].
        #[arg(long, default_value_t = 600.0, value_parser = positive, allow_hyphen_values = true)]
        period: f64,
        /// Simulated time [s] (4 h = 14400).
        #[arg(long, default_value_t = 3600.0, value_parser = positive, allow_hyphen_values = true)]
        duration: f64,
        /// Length of each reported window [s].
        #[arg(long, default_value_t = 600.0, value_parser = positive, allow_hyphen_values = true)]
        window: f64,
        /// Seeds of the measurement noise, comma separated: one run per seed.
        #[arg(long, value_delimiter = ',', default_values_t = [1u64, 2, 3])]
        seeds: Vec<u64>,
        /// Noise std on measured q [rad] (0 = none).
        #[arg(long, default_value_t = 1e-4, value_parser = non_negative, allow_hyphen_values = true)]
        noise_q: f64,
        /// Noise std on measured qd [rad/s] (0 = none).
        #[arg(long, default_value_t = 1e-3, value_parser = non_negative, allow_hyphen_values = true)]
        noise_qd: f64,
        /// Per-joint torque limit [N m] (> 0: the soak counts the periods at the limit).
        #[arg(long, default_value_t = 200.0, value_parser = positive, allow_hyphen_values = true)]
        torque_limit: f64,
        /// Seeds run at once (default: the available cores; 1 = one after the other).
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
        jobs: Option<u16>,
        /// Also plot every adaptive norm and the time at the limit per window, one line per
        /// seed, into this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Every measured case of the reproduction, as a Markdown report.
    Study {
        #[arg(long, default_value = "docs/results.md")]
        out: PathBuf,
        /// Length of the long ground run [s].
        #[arg(long, default_value_t = 900.0, value_parser = positive, allow_hyphen_values = true)]
        long: f64,
        /// Cases run at once (default: the available cores; 1 = one after the other). The
        /// report is byte-identical whatever the number.
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
        jobs: Option<u16>,
    },
    /// What issue 14 asks of the learning variant `farc-learning`, measured, as a
    /// Markdown report (cases on all cores; a few minutes). Sections after the marker line
    /// of an existing file (4 h soak tables, each with its command) are kept.
    Learning {
        #[arg(long, default_value = "docs/learning.md")]
        out: PathBuf,
        /// The figure of the learning along one run (PNG), linked from the report.
        #[arg(long, default_value = "docs/figures/learning.png")]
        figure: PathBuf,
    },
}

fn progress(total: usize, quiet: bool, label: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total as u64);
    pb.set_style(
        ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} periods ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(label.to_string());
    pb
}

/// Run one scenario: rows streamed to the CSV file and the bag as they are produced,
/// metrics over [2, T]. Returns the rows for figures if `keep_rows`, decimated to at most
/// [`DecimatedRows::DEFAULT_CAPACITY`] (memory does not grow with the duration).
fn run_case(
    scenario: &Scenario,
    spec: &ControllerSpec,
    csv: Option<&Path>,
    bag: Option<&Path>,
    keep_rows: bool,
    quiet: bool,
    label: &str,
) -> Result<(RunSummary, Vec<Row>, Metrics)> {
    let pb = progress(scenario.periods(), quiet, label);
    let mut recorder = match bag {
        Some(dir) => Some(BagRecorder::create(dir, scenario, spec.name())?),
        None => None,
    };
    let mut bag_err = None;
    let mut writer = match csv {
        Some(path) => {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
            Some(CsvWriter::new(BufWriter::new(f), scenario.arm.n())?)
        }
        None => None,
    };
    let mut rows = keep_rows.then(|| DecimatedRows::new(DecimatedRows::DEFAULT_CAPACITY));
    let mut seen = 0u64;
    let mut acc = MetricsAcc::new(scenario.arm.n(), 2.0, scenario.duration);
    let mut io_err = None;
    let summary = run_with(scenario, spec, |r| {
        if let Some(w) = writer.as_mut()
            && let Err(e) = w.write(r)
        {
            io_err.get_or_insert(e);
        }
        if bag_err.is_none()
            && let Some(b) = recorder.as_mut()
            && let Err(e) = b.add(r)
        {
            bag_err = Some(e);
        }
        acc.add(r);
        if let Some(d) = rows.as_mut() {
            d.push(r);
        }
        seen += 1;
        if seen.is_multiple_of(1000) {
            pb.set_position(seen);
        }
    })?;
    pb.finish_and_clear();
    if let Some(e) = io_err {
        return Err(e.into());
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    if let Some(e) = bag_err {
        return Err(e.into());
    }
    if let Some(b) = recorder {
        let meta = b.finish()?;
        eprintln!(
            "wrote bag {} ({} messages on {} topics)",
            bag.map(Path::display).expect("a recorder has a path"),
            meta.message_count,
            meta.topics.len()
        );
    }
    Ok((
        summary,
        rows.map_or_else(Vec::new, DecimatedRows::into_rows),
        acc.finish(),
    ))
}

/// One soak run: a Markdown table, one row per window, and the same windows as samples
/// for a plot (`t` = the window's end).
fn soak(
    sc: &Scenario,
    spec: &ControllerSpec,
    window: f64,
    limit: f64,
    seed: u64,
) -> Result<(String, Vec<farc_tools::analysis::AdaptiveSample>)> {
    use farc_controller::AdaptiveNorms;
    use farc_tools::analysis::AdaptiveSample;
    use std::fmt::Write as _;
    struct W {
        task_sq: f64,
        task_max: f64,
        tau_peak: f64,
        saturated: usize,
        samples: usize,
        peak: AdaptiveNorms,
    }
    let fresh = || W {
        task_sq: 0.0,
        task_max: 0.0,
        tau_peak: 0.0,
        saturated: 0,
        samples: 0,
        peak: AdaptiveNorms::empty(),
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "seed {seed} (max = largest absolute component)\n\n| window (s) | task RMS (mm) | task max (mm) | peak τ (N·m) | at limit (%) | max θ_u | ‖θ_u‖ | max θ_w | ‖θ_w‖ | max ε̂ | min δ |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut w = fresh();
    let mut start = 0.0;
    let dt = sc.dt();
    let mut samples: Vec<AdaptiveSample> = Vec::new();
    let mut flush = |w: &W, from: f64, to: f64, out: &mut String| {
        let k = w.samples.max(1) as f64;
        samples.push(AdaptiveSample {
            t: to,
            delta: Some(w.peak.delta),
            theta_u_max: Some(w.peak.theta_u_max),
            theta_w_max: Some(w.peak.theta_w_max),
            theta_u_norm: Some(w.peak.theta_u_norm),
            theta_w_norm: Some(w.peak.theta_w_norm),
            eps_hat_max: Some(w.peak.eps_hat_max),
            adaptive_max: None,
            saturated_fraction: Some(w.saturated as f64 / k),
            prediction_error: None,
        });
        let _ = writeln!(
            out,
            "| {from:.0}–{to:.0} | {:.4} | {:.4} | {:.1} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2e} | {:.4} |",
            (w.task_sq / k).sqrt() * 1e3,
            w.task_max * 1e3,
            w.tau_peak,
            100.0 * w.saturated as f64 / k,
            w.peak.theta_u_max,
            w.peak.theta_u_norm,
            w.peak.theta_w_max,
            w.peak.theta_w_norm,
            w.peak.eps_hat_max,
            w.peak.delta,
        );
    };
    let s = run_with(sc, spec, |r| {
        if r.t >= start + window - 0.5 * dt {
            flush(&w, start, start + window, &mut out);
            w = fresh();
            start += window;
        }
        let e = r.task_error();
        w.task_sq += e * e;
        w.task_max = w.task_max.max(e);
        let peak = r.tau.iter().fold(0.0f64, |a, t| a.max(t.abs()));
        w.tau_peak = w.tau_peak.max(peak);
        if peak >= limit - 1e-9 {
            w.saturated += 1;
        }
        w.samples += 1;
        w.peak.peak(&r.adaptive);
    })?;
    if w.samples > 0 {
        flush(&w, start, sc.duration.min(start + window), &mut out);
    }
    let _ = writeln!(
        out,
        "\nwhole run: {}; peak τ {:.1} / {:.1} N·m; adaptive peaks {:?}\n",
        match &s.diverged {
            None => "no divergence".to_string(),
            Some(d) => format!("**diverged at {:.3} s**: {}", d.t, d.reason),
        },
        s.tau_peak[0],
        s.tau_peak.get(1).copied().unwrap_or(0.0),
        s.adaptive_peak
    );
    Ok((out, samples))
}

/// The summary table's header for `n` joints (a joint RMS column per joint).
fn print_table_header(n: usize) {
    let joints: String = (1..=n).map(|i| format!(" q{i} RMS (mrad) |")).collect();
    let taus: Vec<String> = (1..=n).map(|i| format!("tau{i}")).collect();
    println!(
        "| case | task RMS [2,T] (mm) | task max (mm) |{joints} peak {} (N m) | status |",
        taus.join("/")
    );
    println!("|---|---|---|{}---|---|", "---|".repeat(n));
}

fn print_row(label: &str, s: &RunSummary, m: &Metrics) {
    let status = match &s.diverged {
        None => "ok".to_string(),
        Some(d) => format!("diverged at {:.3} s: {}", d.t, d.reason),
    };
    let joints: String = m
        .joint_rms
        .iter()
        .map(|e| format!(" {:.4} |", e * 1e3))
        .collect();
    let taus: Vec<String> = s.tau_peak.iter().map(|t| format!("{t:.1}")).collect();
    println!(
        "| {label} | {:.4} | {:.4} |{joints} {} | {status} |",
        m.task_rms * 1e3,
        m.task_max * 1e3,
        taus.join(" / "),
    );
}

fn paper(out: &Path, quiet: bool) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let switch = Schedule::GroundThenSpace { switch_at: 5.0 };
    let mut results = Vec::new();
    print_table_header(2);
    for (sched, tag) in [
        (Schedule::Ground, "ground"),
        (Schedule::Space, "space"),
        (switch, "switch"),
    ] {
        for named in [Named::Farc, Named::Pd] {
            let sc = Scenario::paper(sched);
            let csv = out.join(format!("{}_{tag}.csv", named.slug()));
            let label = format!("{} — {}", named.label(), sched.name());
            let (s, rows, m) = run_case(
                &sc,
                &named.spec(None),
                Some(&csv),
                None,
                true,
                quiet,
                &label,
            )?;
            print_row(&label, &s, &m);
            results.push((named, tag, rows));
        }
    }
    let get = |named: Named, tag: &str| -> &[Row] {
        &results
            .iter()
            .find(|(n, t, _)| *n == named && *t == tag)
            .expect("ran")
            .2
    };
    plots::tracking_figure(
        &out.join("fig3_pd_ground.png"),
        "Fig. 3 — PD + gravity term on the ground",
        get(Named::Pd, "ground"),
    )?;
    plots::tracking_figure(
        &out.join("fig4_pd_space.png"),
        "Fig. 4 — the same PD in orbit",
        get(Named::Pd, "space"),
    )?;
    plots::tracking_figure(
        &out.join("fig5_farc_ground.png"),
        "Fig. 5 — FARC on the ground",
        get(Named::Farc, "ground"),
    )?;
    plots::tracking_figure(
        &out.join("fig6_farc_space.png"),
        "Fig. 6 — FARC in orbit (same parameters)",
        get(Named::Farc, "space"),
    )?;
    plots::tracking_figure(
        &out.join("fig6b_farc_switch.png"),
        "FARC through the ground-to-orbit switch at t = 5 s",
        get(Named::Farc, "switch"),
    )?;
    plots::error_figure(
        &out.join("fig7_errors.png"),
        "Fig. 7 — tracking errors through the switch at t = 5 s, FARC against PD",
        &[
            ("FARC", get(Named::Farc, "switch")),
            ("PD + gravity", get(Named::Pd, "switch")),
        ],
        &[(5.0, "switch to orbit".into())],
    )?;
    plots::base_figure(
        &out.join("base_space.png"),
        "Base pose in orbit (free-floating base)",
        &[
            ("FARC", get(Named::Farc, "space")),
            ("PD + gravity", get(Named::Pd, "space")),
        ],
    )?;
    eprintln!("wrote CSV files and figures to {}", out.display());
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Paper { out } => paper(&out, cli.quiet),
        Command::Learning { out, figure } => {
            farc_tools::learning_report::figure(&figure)
                .with_context(|| format!("the figure {}", figure.display()))?;
            eprintln!("wrote {}", figure.display());
            let report = farc_tools::learning_report::report()?;
            let old = std::fs::read_to_string(&out).unwrap_or_default();
            let text = farc_tools::study::keep_marked_sections(report, &old);
            std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        Command::Run {
            model,
            switch_at,
            controller,
            duration,
            rate,
            substeps,
            initial_error,
            noise_q,
            noise_qd,
            seed,
            delay,
            torque_limit,
            arm,
            csv,
            plot,
            bag,
        } => {
            let schedule = match model {
                Model::Ground => Schedule::Ground,
                Model::Space => Schedule::Space,
                Model::Switch => Schedule::GroundThenSpace { switch_at },
                Model::Alternate => usage_error("--model alternate is for `soak`"),
            };
            if matches!(model, Model::Switch) && switch_at >= duration {
                usage_error(format!(
                    "--switch-at {switch_at} s is not before --duration {duration} s: the run would never switch"
                ));
            }
            let mut sc = Scenario::paper(schedule);
            if let Some(path) = arm {
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?;
                sc.arm = ArmParams::from_toml_str(&text)
                    .with_context(|| format!("in {}", path.display()))?;
            }
            let n = sc.arm.n();
            // Two joints: the Table 2 circle; other n: a joint-space sinusoid.
            sc.trajectory = closed_loop::cases::trajectory_for(n);
            let initial_error = if initial_error.is_empty() {
                vec![0.0; n]
            } else {
                initial_error
            };
            if initial_error.len() != n {
                usage_error(format!(
                    "--initial-error needs one value per joint, comma separated: the arm has {n} joints, {} given",
                    initial_error.len()
                ));
            }
            sc.duration = duration;
            sc.rate_hz = rate;
            sc.substeps = substeps;
            sc.initial_error = initial_error;
            sc.delay_periods = delay;
            if noise_q > 0.0 || noise_qd > 0.0 {
                sc.noise = Some(Noise {
                    q_std: noise_q,
                    qd_std: noise_qd,
                    seed,
                });
            }
            let label = format!("{} — {}", controller.label(), schedule.name());
            let (s, rows, m) = run_case(
                &sc,
                &controller.spec_for_scenario(torque_limit, &sc),
                Some(&csv),
                bag.as_deref(),
                plot,
                cli.quiet,
                &label,
            )?;
            print_table_header(sc.arm.n());
            print_row(&label, &s, &m);
            if plot {
                let png = csv.with_extension("png");
                plots::tracking_figure(&png, &label, &rows)?;
                eprintln!("wrote {}", png.display());
            }
            eprintln!("wrote {}", csv.display());
            Ok(())
        }
        Command::Soak {
            controller,
            model,
            period,
            duration,
            window,
            seeds,
            noise_q,
            noise_qd,
            torque_limit,
            jobs,
            plot,
        } => {
            let schedule = match model {
                Model::Ground => Schedule::Ground,
                Model::Space => Schedule::Space,
                Model::Alternate => Schedule::Alternating { period },
                Model::Switch => usage_error("soak takes --model ground, space or alternate"),
            };
            let spec = controller.spec(Some(torque_limit));
            let spec = &spec;
            type Soaked = (String, Vec<farc_tools::analysis::AdaptiveSample>);
            let tasks: Vec<Task<'_, Result<Soaked>>> = seeds
                .iter()
                .map(|&seed| {
                    Box::new(move || {
                        let mut sc = Scenario::paper(schedule);
                        sc.duration = duration;
                        sc.noise = Some(Noise {
                            q_std: noise_q,
                            qd_std: noise_qd,
                            seed,
                        });
                        soak(&sc, spec, window, torque_limit, seed)
                    }) as Task<'_, Result<Soaked>>
                })
                .collect();
            let results = run_jobs(jobs.map_or_else(default_threads, usize::from), tasks);
            println!(
                "{} — {}, {:.0} s, noise {noise_q} rad / {noise_qd} rad/s, |tau| <= {torque_limit} N m\n",
                controller.label(),
                schedule.name(),
                duration
            );
            let results = results.into_iter().collect::<Result<Vec<Soaked>>>()?;
            for (table, _) in &results {
                println!("{table}");
            }
            if let Some(png) = plot {
                let labels: Vec<String> = seeds.iter().map(|s| format!("seed {s}")).collect();
                let runs: Vec<(&str, &[farc_tools::analysis::AdaptiveSample])> = labels
                    .iter()
                    .zip(&results)
                    .map(|(l, (_, w))| (l.as_str(), w.as_slice()))
                    .collect();
                let title = format!(
                    "{} — {}, {:.0} s: per {:.0} s window (peaks; delta: its minimum)",
                    controller.label(),
                    schedule.name(),
                    duration,
                    window
                );
                plots::adaptive_figure(&png, &title, &runs)
                    .with_context(|| format!("writing {}", png.display()))?;
                eprintln!("wrote {}", png.display());
            }
            Ok(())
        }
        Command::Study { out, long, jobs } => {
            let threads = jobs.map_or_else(default_threads, usize::from);
            let mut report = farc_tools::study::report_with_threads(long, threads)?;
            if let Some(dir) = out.parent() {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            // Sections measured by other commands (long soaks) follow the marker and are
            // kept as they are.
            if let Ok(old) = std::fs::read_to_string(&out) {
                report = farc_tools::study::keep_marked_sections(report, &old);
            }
            std::fs::write(&out, report).with_context(|| format!("writing {}", out.display()))?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
    }
}
