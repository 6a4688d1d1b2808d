//! The `farc_offline` command as a user runs it: the paper job writes its CSV files and
//! figures and prints the summary; bad input gets a clear error and a non-zero exit.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_farc_offline"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("farc_offline_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The main job writes every CSV and figure, and the table shows FARC tracking and PD
/// failing in orbit.
#[test]
fn paper_job_writes_csv_figures_and_summary() {
    let out = tmp("paper");
    let o = bin()
        .args(["paper", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert!(stdout.contains("| FARC (bounded) — space |"), "{stdout}");
    for f in ["farc_ground.csv", "pd_space.csv", "farc_switch.csv"] {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        assert_eq!(
            text.lines().count(),
            10_001,
            "{f}: header + one row per 1 ms period"
        );
    }
    for f in [
        "fig3_pd_ground.png",
        "fig4_pd_space.png",
        "fig5_farc_ground.png",
        "fig6_farc_space.png",
        "fig7_errors.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
        assert!(
            bytes.len() > 20_000,
            "{f} has content ({} bytes)",
            bytes.len()
        );
    }
}

/// `run` honours its options (noise, delay, limit) and writes the requested CSV.
#[test]
fn run_writes_the_requested_csv() {
    let out = tmp("run");
    let csv = out.join("x.csv");
    let o = bin()
        .args([
            "run",
            "--quiet",
            "--model",
            "switch",
            "--switch-at",
            "0.5",
            "--controller",
            "farc",
        ])
        .args([
            "--duration",
            "1",
            "--noise-q",
            "1e-4",
            "--noise-qd",
            "1e-3",
            "--seed",
            "3",
        ])
        .args(["--delay", "1", "--torque-limit", "200", "--plot", "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 1001);
    assert!(text.lines().last().unwrap().contains(",space,"));
    assert!(out.join("x.png").exists());
}

/// A broken arm file is rejected with the file name and the offending value.
#[test]
fn bad_arm_file_is_a_clear_error() {
    let out = tmp("bad");
    let arm = out.join("arm.toml");
    std::fs::write(
        &arm,
        "[base]\nb0 = [0.5, 0.0]\nmass = 40.0\ninertia = -1.0\n[[links]]\na=0.5\nb=0.5\nmass=4.0\ninertia=0.3\n",
    )
    .unwrap();
    let o = bin()
        .args(["run", "--quiet", "--duration", "0.1", "--arm"])
        .arg(&arm)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains("arm.toml") && err.contains("base.inertia") && err.contains("-1"),
        "{err}"
    );
}

/// `soak` prints one table per seed with a row per window and the whole run's verdict;
/// `--model alternate` switches models (the second window is orbit, where the default
/// tracks ten times better than on the ground).
#[test]
fn soak_prints_a_window_table_per_seed() {
    let o = bin()
        .args([
            "soak",
            "--controller",
            "farc",
            "--model",
            "alternate",
            "--period",
            "10",
            "--duration",
            "20",
            "--window",
            "10",
            "--seeds",
            "4,5",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    for seed in ["seed 4", "seed 5"] {
        assert!(stdout.contains(seed), "{stdout}");
    }
    assert_eq!(stdout.matches("| 0–10 |").count(), 2, "{stdout}");
    assert_eq!(stdout.matches("| 10–20 |").count(), 2, "{stdout}");
    assert_eq!(stdout.matches("no divergence").count(), 2, "{stdout}");
    let rms = |window: &str| -> f64 {
        let line = stdout.lines().find(|l| l.starts_with(window)).unwrap();
        line.split('|').nth(2).unwrap().trim().parse().unwrap()
    };
    assert!(
        rms("| 10–20 |") < 0.5 * rms("| 0–10 |"),
        "orbit tracks better than ground: {stdout}"
    );
    let bad = bin()
        .args(["soak", "--model", "switch", "--duration", "1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}

/// `run --csv` streams its rows to the file as they are produced (it keeps no copy of the
/// run): the file is byte for byte what writing every row of the same scenario, collected
/// in memory by `runner::run`, through `CsvWriter` gives.
#[test]
fn streamed_run_csv_is_byte_identical_to_writing_the_collected_rows() {
    use closed_loop::cases::Named;
    use closed_loop::runner::{Noise, Scenario, Schedule, run};
    use farc_tools::csv::CsvWriter;
    let out = tmp("streamed");
    let csv = out.join("s.csv");
    let o = bin()
        .args(["run", "--quiet", "--model", "switch", "--switch-at", "1"])
        .args(["--duration", "2", "--noise-q", "1e-4", "--noise-qd", "1e-3"])
        .args(["--seed", "5", "--torque-limit", "200", "--plot", "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let streamed = std::fs::read(&csv).unwrap();

    let mut sc = Scenario::paper(Schedule::GroundThenSpace { switch_at: 1.0 });
    sc.duration = 2.0;
    sc.noise = Some(Noise {
        q_std: 1e-4,
        qd_std: 1e-3,
        seed: 5,
    });
    // No --controller: the CLI's default, as `run` builds it.
    let (_, rows) = run(
        &sc,
        &Named::FarcLearning.spec_for_scenario(Some(200.0), &sc),
    )
    .unwrap();
    assert_eq!(rows.len(), 2000);
    let mut w = CsvWriter::new(Vec::new(), 2).unwrap();
    rows.iter().for_each(|r| w.write(r).unwrap());
    let collected = w.finish().unwrap();
    assert!(
        streamed == collected,
        "streamed CSV ({} bytes) differs from the collected rows' ({} bytes)",
        streamed.len(),
        collected.len()
    );
    assert!(out.join("s.png").exists());
}

/// `soak` runs its seeds on `--jobs` threads and prints them in the order given, the same
/// bytes whatever the number; `--jobs 0` is refused.
#[test]
fn soak_prints_the_same_whatever_the_jobs() {
    let soak = |jobs: &str| {
        let o = bin()
            .args([
                "soak",
                "--duration",
                "2",
                "--window",
                "1",
                "--seeds",
                "3,1,2",
            ])
            .args(["--jobs", jobs])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let one = soak("1");
    assert_eq!(soak("3"), one);
    let (a, b, c) = (
        one.find("seed 3").unwrap(),
        one.find("seed 1").unwrap(),
        one.find("seed 2").unwrap(),
    );
    assert!(a < b && b < c, "{one}");
    let zero = bin()
        .args(["study", "--jobs", "0", "--out"])
        .arg(tmp("jobs0").join("r.md"))
        .output()
        .unwrap();
    assert!(!zero.status.success());
    assert!(String::from_utf8(zero.stderr).unwrap().contains("--jobs"));
}

/// `run --arm` takes a three-link arm: the CSV and the summary have three joints' columns
/// and the run tracks; an initial error of the wrong length is a clear error.
#[test]
fn run_takes_a_three_link_arm_file() {
    let out = tmp("three");
    let csv = out.join("t.csv");
    let arm = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../plant_sim/config/three_link_arm.toml"
    );
    let o = bin()
        .args(["run", "--quiet", "--model", "space", "--duration", "1"])
        .args(["--torque-limit", "200", "--arm", arm, "--csv"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.contains(",q_3,") && header.contains(",tau_3,"),
        "{header}"
    );
    assert_eq!(text.lines().count(), 1001);
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(table.contains("| ok |"), "{table}");
    // The summary has a column for every joint.
    assert!(
        table.contains("| q3 RMS (mrad) |") && table.contains("peak tau1/tau2/tau3"),
        "{table}"
    );
    let bad = bin()
        .args([
            "run",
            "--quiet",
            "--duration",
            "0.1",
            "--initial-error",
            "0.1,0.1",
        ])
        .args(["--arm", arm, "--csv"])
        .arg(out.join("bad.csv"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8(bad.stderr).unwrap();
    assert!(err.contains("3 joints") && err.contains("2 given"), "{err}");
}

/// Every usage error exits 2 with a message naming the option and the value it refused:
/// negative or zero times and rates, negative noise and limits, a switch after the end, a
/// joint count that does not match, `alternate` outside `soak`.
#[test]
fn usage_errors_exit_2_and_name_the_option() {
    let out = tmp("usage");
    let csv = out.join("never.csv");
    let cases: &[(&[&str], &[&str])] = &[
        (&["--duration", "-1"], &["--duration", "-1", "> 0"]),
        (&["--duration", "0"], &["--duration", "> 0"]),
        (&["--rate", "-5"], &["--rate", "-5"]),
        (&["--noise-q", "-1e-4"], &["--noise-q", ">= 0"]),
        (&["--torque-limit", "-3"], &["--torque-limit", "-3"]),
        (&["--substeps", "0"], &["--substeps"]),
        (
            &["--model", "switch", "--switch-at", "20"],
            &["--switch-at 20", "--duration 10", "never switch"],
        ),
        (
            &["--initial-error", "0.1"],
            &["--initial-error", "2 joints", "1 given"],
        ),
        (&["--model", "alternate"], &["alternate", "soak"]),
    ];
    for (args, needles) in cases {
        let o = bin()
            .args(["run", "--quiet", "--csv"])
            .arg(&csv)
            .args(*args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{args:?}: {n:?} not in {err}");
        }
        assert!(!csv.exists(), "{args:?}: nothing is run on a usage error");
    }
}

/// `--torque-limit 0` is "no limit", as the controller node's `torque_limit`: the same run
/// as without the option; a negative initial error is a value, not a flag.
#[test]
fn torque_limit_zero_means_no_limit_and_negative_values_parse() {
    let out = tmp("limit0");
    let run = |name: &str, extra: &[&str]| {
        let csv = out.join(name);
        let o = bin()
            .args([
                "run",
                "--quiet",
                "--duration",
                "0.5",
                "--initial-error",
                "-0.1,0.05",
            ])
            .args(extra)
            .arg("--csv")
            .arg(&csv)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(csv).unwrap()
    };
    let none = run("none.csv", &[]);
    assert_eq!(run("zero.csv", &["--torque-limit", "0"]), none);
    // A start 0.1 rad off makes the default law ask for kN m: a real limit differs.
    assert_ne!(run("limited.csv", &["--torque-limit", "200"]), none);
}

/// An output that cannot be written exits 1 and names the path.
#[test]
fn unwritable_output_exits_1_and_names_the_path() {
    for args in [
        &[
            "run",
            "--quiet",
            "--duration",
            "0.1",
            "--csv",
            "/proc/farc_nope/run.csv",
        ][..],
        &["paper", "--quiet", "--out", "/proc/farc_nope/paper"][..],
    ] {
        let o = bin().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("/proc/farc_nope"), "{args:?}: {err}");
    }
}

/// The help text is a user's: units read `[s]`, never with the backslashes that escape
/// them for rustdoc.
#[test]
fn help_shows_units_in_plain_brackets() {
    for sub in ["run", "soak", "paper", "study", "learning"] {
        let o = bin().args([sub, "--help"]).output().unwrap();
        assert!(o.status.success(), "{sub} --help: {o:?}");
        let help = String::from_utf8_lossy(&o.stdout);
        assert!(
            !help.contains('\\'),
            "{sub} --help shows a backslash:\n{help}"
        );
    }
    let o = bin().args(["run", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(help.contains("Simulated time [s]"), "{help}");
}

/// `soak --plot` writes a PNG of the windows' adaptive norms beside the tables, and the
/// tables are those of the same soak without it.
#[test]
fn soak_plot_writes_a_png_and_leaves_the_tables_unchanged() {
    let out = tmp("soak_plot");
    let png = out.join("soak.png");
    let args = ["soak", "--duration", "4", "--window", "2", "--seeds", "1,2"];
    let plain = bin().args(args).output().unwrap();
    let plotted = bin().args(args).arg("--plot").arg(&png).output().unwrap();
    assert!(
        plotted.status.success(),
        "{}",
        String::from_utf8_lossy(&plotted.stderr)
    );
    assert_eq!(plotted.stdout, plain.stdout);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file");
    let stderr = String::from_utf8_lossy(&plotted.stderr);
    assert!(
        stderr.contains("wrote") && stderr.contains("soak.png"),
        "{stderr}"
    );
}
