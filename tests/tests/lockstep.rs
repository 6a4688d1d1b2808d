//! Claim: with the plant in lockstep (one period per command, `/clock` published) and the
//! controller on sim time, the DDS closed loop reproduces the offline runner's time series
//! (`closed_loop::run_with`, same scenario) to 1e-9 in q, qd and tau — the nodes run exactly
//! the pure core, and nothing is lost or reordered on the wire.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use closed_loop::cases::Named;
use closed_loop::runner::{Scenario, Schedule, run};
use msgs::topics::{self, Topic};
use system_tests::{NodeProcess, context, domain_id};

#[test]
fn lockstep_dds_loop_matches_the_offline_runner() {
    let domain = domain_id();
    let ctx = context(domain);
    let mut node = ctx
        .new_node(
            ros2_client::NodeName::new("/", "lockstep_recorder").unwrap(),
            ros2_client::NodeOptions::new(),
        )
        .unwrap();
    let topic = node
        .create_topic(
            &ros2_client::Name::parse(topics::JOINT_STATES).unwrap(),
            msgs::ros2::message_type_name::<msgs::JointState>(),
            &topics::LOCKSTEP_READER.into(),
        )
        .unwrap();
    let sub = node
        .create_subscription::<msgs::JointState>(&topic, Some(topics::LOCKSTEP_READER.into()))
        .unwrap();
    let _ = topics::JointStatesTopic::NAME;

    let mut plant = NodeProcess::start("plant_sim", domain, &["-p", "lockstep:=true"]);
    // The recorder is a volatile reader: a state written before it is matched is not
    // resent to it. Under a parallel build its discovery once took longer than the
    // controller's, and the state at t = 0 was missed (loaded run, 2026-12-22). So the
    // controller starts only once the recorder has the first state (the lockstep plant
    // publishes it again every second until a command comes), and nothing after it can be
    // missed by a late match.
    let mut states: BTreeMap<i64, msgs::JointState> = BTreeMap::new();
    let matched_by = Instant::now() + Duration::from_secs(60);
    while !states.contains_key(&0) {
        assert!(
            Instant::now() < matched_by,
            "the recorder got no state at t = 0 within 60 s\nplant:\n{}",
            plant.log()
        );
        match sub.take() {
            Ok(Some((msg, _))) => {
                states.insert(msg.header.stamp.to_nanos(), msg);
            }
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    let mut ctrl = NodeProcess::start("farc_controller", domain, &["-p", "use_sim_time:=true"]);

    // Record until 2 s of simulated time.
    let end_ns = 2_000_000_000i64;
    let deadline = Instant::now() + Duration::from_secs(90);
    while states.keys().next_back().is_none_or(|&t| t < end_ns) {
        assert!(
            Instant::now() < deadline,
            "lockstep stalled at {:?} ns\nplant:\n{}\ncontroller:\n{}",
            states.keys().next_back(),
            plant.log(),
            ctrl.log()
        );
        match sub.take() {
            Ok(Some((msg, _))) => {
                states.insert(msg.header.stamp.to_nanos(), msg);
            }
            _ => std::thread::sleep(Duration::from_micros(200)),
        }
    }
    assert_eq!(
        ctrl.stop(Duration::from_secs(5)),
        Some(0),
        "controller exit"
    );
    assert_eq!(plant.stop(Duration::from_secs(5)), Some(0), "plant exit");

    // The same scenario offline: 2 s, 1 kHz, RK4 with the plant node's 4 sub-steps
    // (max_substep 0.25 ms), starting where the node starts.
    let mut sc = Scenario::paper(Schedule::Ground);
    sc.duration = 2.0;
    sc.substeps = 4;
    sc.initial_state = Some((
        plant_sim::PAPER_CIRCLE_START_Q.to_vec(),
        plant_sim::PAPER_CIRCLE_START_QD.to_vec(),
    ));
    // The node's default law (farc-learning, its fuzzy sets over the circle's range) and
    // its default torque limit, 200 N m (not reached on this run).
    let (summary, rows) = run(
        &sc,
        &Named::FarcLearning.spec_for_scenario(Some(200.0), &sc),
    )
    .unwrap();
    assert!(summary.diverged.is_none());
    assert_eq!(rows.len(), 2000);

    let (mut dq, mut dqd, mut dtau) = (0.0f64, 0.0f64, 0.0f64);
    for (k, row) in rows.iter().enumerate() {
        let t = k as i64 * 1_000_000;
        let s = states
            .get(&t)
            .unwrap_or_else(|| panic!("no state at {t} ns (k = {k})"));
        assert_eq!(s.name, vec!["joint1", "joint2"]);
        for i in 0..2 {
            dq = dq.max((s.position[i] - row.q[i]).abs());
            dqd = dqd.max((s.velocity[i] - row.qd[i]).abs());
        }
        // The effort published at t_{k+1} is the torque applied over [t_k, t_{k+1}).
        let next = states.get(&(t + 1_000_000)).expect("next state");
        for i in 0..2 {
            dtau = dtau.max((next.effort[i] - row.tau[i]).abs());
        }
    }
    assert!(
        dq < 1e-9 && dqd < 1e-9 && dtau < 1e-9,
        "max differences q {dq:e}, qd {dqd:e}, tau {dtau:e}"
    );
    // The run is not trivial: the arm moved and torques were applied.
    assert!(rows.iter().any(|r| r.tau[0].abs() > 10.0));
}
