//! The offline bag and its analysis: an offline run written as a bag and analysed gives
//! exactly the metrics of the runner's own rows at the bag's sampling, finds the switch,
//! and every kind of unusable bag gets its own clear error.

use std::path::PathBuf;
use std::process::Command;

use closed_loop::cases::Named;
use closed_loop::runner::{Row, Scenario, Schedule, run};
use closed_loop::{MetricsAcc, metrics};
use farc_tools::analysis::{AnalysisError, Options, analyse};
use farc_tools::bag::{BagRecorder, MONITOR_EVERY};
use msgs::{Float64MultiArray, Header, JointState, Time};
use rosbag2::{McapBagWriter, QosProfile};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("farc-bag-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn switch_run(duration: f64) -> (Scenario, Vec<Row>) {
    let mut sc = Scenario::paper(Schedule::GroundThenSpace { switch_at: 2.0 });
    sc.duration = duration;
    let (s, rows) = run(&sc, &Named::Farc.spec(Some(200.0))).unwrap();
    assert!(s.diverged.is_none());
    (sc, rows)
}

fn write_bag(dir: &std::path::Path, sc: &Scenario, rows: &[Row]) {
    let mut rec = BagRecorder::create(dir, sc, "farc").unwrap();
    for r in rows {
        rec.add(r).unwrap();
    }
    rec.finish().unwrap();
}

#[test]
fn offline_bag_analysis_equals_the_runner_rows() {
    let root = tmp("equal");
    let (sc, rows) = switch_run(4.0);
    let dir = root.join("bag");
    write_bag(&dir, &sc, &rows);

    let report = analyse(&dir, &Options::default()).unwrap();
    assert_eq!(report.joints, vec!["joint1", "joint2"]);
    assert_eq!(report.switches.len(), 1);
    assert!(
        (report.switches[0].0 - 2.0).abs() < 1e-9,
        "{:?}",
        report.switches
    );
    assert_eq!(report.switches[0].1, "space");
    assert_eq!(report.phases.len(), 2);
    assert_eq!(report.phases[0].mode, "ground");
    assert_eq!(report.phases[1].mode, "space");
    assert_eq!(report.unpaired_errors, 0);

    // The runner's rows at the monitor sampling, same windows: identical metrics.
    let sampled: Vec<Row> = rows
        .iter()
        .step_by(MONITOR_EVERY as usize)
        .cloned()
        .collect();
    assert_eq!(report.rows.len(), sampled.len());
    for (p, skip) in [(&report.phases[0], 0.0), (&report.phases[1], 0.0)] {
        let m = metrics(&sampled, p.from_s + skip, p.to_s);
        assert_eq!(p.all.samples, m.samples);
        assert!(
            (p.all.task_rms - m.task_rms).abs() < 1e-12,
            "{} vs {}",
            p.all.task_rms,
            m.task_rms
        );
        assert!((p.all.task_max - m.task_max).abs() < 1e-12);
        for j in 0..2 {
            assert!((p.all.joint_rms[j] - m.joint_rms[j]).abs() < 1e-12);
            assert!((p.all.joint_max[j] - m.joint_max[j]).abs() < 1e-12);
        }
    }
    let settled = metrics(&sampled, 2.0 + 1.0, 4.0);
    let opts = Options {
        skip_s: 1.0,
        ..Default::default()
    };
    let r1 = analyse(&dir, &opts).unwrap();
    assert_eq!(r1.phases[1].settled.samples, settled.samples);
    assert!((r1.phases[1].settled.task_rms - settled.task_rms).abs() < 1e-12);

    // Peak torques at the full command rate equal the runner's, per phase.
    let mut ground = MetricsAcc::new(2, 0.0, 2.0);
    let mut space = MetricsAcc::new(2, 2.0, 4.0);
    rows.iter().for_each(|r| {
        ground.add(r);
        space.add(r);
    });
    for (p, acc) in [(&report.phases[0], ground), (&report.phases[1], space)] {
        let m = acc.finish();
        for j in 0..2 {
            assert!((p.tau_peak[j] - m.tau_peak[j]).abs() < 1e-12, "{p:?}");
        }
    }

    // Rates of the bag's topics, as the live nodes publish them.
    let rate = |name: &str| {
        report
            .topics
            .iter()
            .find(|t| t.topic == name)
            .map(|t| (t.count, t.rate_hz))
            .unwrap()
    };
    assert_eq!(rate("/joint_states"), (4000, 1000.0));
    assert_eq!(rate("/farc_controller/tracking_error").0, 400);
    assert!((rate("/farc_controller/tracking_error").1 - 100.0).abs() < 1e-9);
    assert_eq!(rate("/diagnostics").0, 4);
    assert_eq!(rate("/parameter_events").0, 1);
    assert_eq!(
        rate("/plant_sim/base_odometry").0,
        200,
        "odometry only in orbit"
    );
    std::fs::remove_dir_all(root).unwrap();
}

fn js(names: &[&str], k: i64) -> JointState {
    JointState {
        header: Header::new(Time::from_nanos(k * 10_000_000), ""),
        name: names.iter().map(|s| s.to_string()).collect(),
        position: vec![0.1; names.len()],
        velocity: vec![0.0; names.len()],
        effort: vec![],
    }
}

#[test]
fn unusable_bags_get_clear_errors() {
    let root = tmp("errors");
    let qos = [QosProfile::keep_last(10, "reliable", "volatile")];

    // Only joint states: the controller's topics are missing.
    let dir = root.join("no_controller");
    let mut w = McapBagWriter::create(&dir).unwrap();
    let t = w.add_topic::<JointState>("/joint_states", &qos).unwrap();
    w.write(t, 1, &js(&["joint1", "joint2"], 0)).unwrap();
    w.finish().unwrap();
    let err = analyse(&dir, &Options::default()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, AnalysisError::MissingTopic { .. }), "{text}");
    assert!(
        text.contains("/farc_controller/tracking_error")
            && text.contains("topics in the bag: /joint_states"),
        "{text}"
    );

    // The tracking error topic with another type.
    let dir = root.join("wrong_type");
    let mut w = McapBagWriter::create(&dir).unwrap();
    w.add_topic::<Float64MultiArray>("/farc_controller/tracking_error", &qos)
        .unwrap();
    w.finish().unwrap();
    let text = analyse(&dir, &Options::default()).unwrap_err().to_string();
    assert!(
        text.contains(
            "has type std_msgs/msg/Float64MultiArray, expected sensor_msgs/msg/JointState"
        ),
        "{text}"
    );

    // A message whose bytes do not decode.
    let dir = root.join("bad_bytes");
    let mut w = McapBagWriter::create(&dir).unwrap();
    let e = w
        .add_topic::<JointState>("/farc_controller/tracking_error", &qos)
        .unwrap();
    w.write(e, 1, &js(&["joint1", "joint2"], 0)).unwrap();
    w.write_serialized(e, 2, &[0, 1, 0, 0, 0xff, 0xff]).unwrap();
    w.finish().unwrap();
    let text = analyse(&dir, &Options::default()).unwrap_err().to_string();
    assert!(
        text.contains("message 1 on /farc_controller/tracking_error does not decode as sensor_msgs/msg/JointState"),
        "{text}"
    );

    // Joint names that are not the requested ones.
    let dir = root.join("names");
    let mut w = McapBagWriter::create(&dir).unwrap();
    let e = w
        .add_topic::<JointState>("/farc_controller/tracking_error", &qos)
        .unwrap();
    let r = w
        .add_topic::<JointState>("/farc_controller/reference", &qos)
        .unwrap();
    let c = w
        .add_topic::<Float64MultiArray>("/effort_controller/commands", &qos)
        .unwrap();
    for k in 0..3 {
        w.write(e, k as u64, &js(&["shoulder", "elbow"], k))
            .unwrap();
        w.write(r, k as u64, &js(&["shoulder", "elbow"], k))
            .unwrap();
        w.write(c, k as u64, &Float64MultiArray::from_data(vec![1.0, 2.0]))
            .unwrap();
    }
    w.finish().unwrap();
    let opts = Options {
        joints: vec!["joint1".into(), "joint2".into()],
        ..Default::default()
    };
    let text = analyse(&dir, &opts).unwrap_err().to_string();
    assert!(
        text.contains("joint joint1 is not in [\"shoulder\", \"elbow\"]"),
        "{text}"
    );
    // With the bag's own names it works.
    assert_eq!(analyse(&dir, &Options::default()).unwrap().rows.len(), 3);
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn farc_bag_cli_reports_and_fails_cleanly() {
    let root = tmp("cli");
    let (sc, rows) = switch_run(3.0);
    let dir = root.join("run");
    write_bag(&dir, &sc, &rows);
    let out = root.join("figs");
    let json = root.join("m.json");
    let o = Command::new(env!("CARGO_BIN_EXE_farc_bag"))
        .args(["analyze", dir.to_str().unwrap(), "--label", "FARC", "--out"])
        .arg(&out)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("Switch to space at t = 2.000 s"),
        "{stdout}"
    );
    assert!(stdout.contains("| ground (settled) |"), "{stdout}");
    for f in [
        "farc_ground_0.png",
        "farc_space_1.png",
        "farc_base.png",
        "errors.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{f}");
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v[0]["label"], "FARC");
    assert_eq!(v[0]["phases"][1]["mode"], "space");

    // Truncated bag: exit code 2 and the reason, no panic.
    let mcap = dir.join("run.mcap");
    let bytes = std::fs::read(&mcap).unwrap();
    std::fs::write(&mcap, &bytes[..bytes.len() / 3]).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_farc_bag"))
        .args(["analyze", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("truncated") && !stderr.contains("panicked"),
        "{stderr}"
    );

    // Not a bag at all.
    let o = Command::new(env!("CARGO_BIN_EXE_farc_bag"))
        .args(["info", root.join("nothing").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no such file or directory"));
    std::fs::remove_dir_all(root).unwrap();
}
