//! `plant_sim` ROS 2 node: simulates the paper's arm (ground model, Eq. 1, or
//! free-floating model, Eq. 5), publishes `/joint_states` (`sensor_msgs/JointState`:
//! position, velocity, applied torque as effort; stamp = simulation time), applies the
//! torques it receives on `/effort_controller/commands` (`std_msgs/Float64MultiArray`,
//! `data[i]` for `joints[i]`) as soon as they arrive, and in the space model publishes the
//! base odometry. `gravity_mode` switches the model at run time.
//!
//! Bad input: a command of the wrong length or with a non-finite value is dropped, counted
//! and warned about at most once a second; the last valid command stays applied until
//! `command_timeout`, after which the torque is zero until a valid command comes.

use plant_sim::node_params as config;
mod sim;

use std::sync::Arc;

use anyhow::Result;
use msgs::topics::{self, Topic};
use ros_node::bootstrap::Start;

const DEFAULT_NAME: &str = "plant_sim";

const HELP: &str = "plant_sim: the simulated arm.\nUsage: plant_sim [--ros-args -p name:=value --params-file FILE -r from:=to]\nParameters: see README (ROS 2 interface), --parameters-markdown, or `ros2 param describe`.";

fn main() -> Result<()> {
    ros_node::bootstrap::init_logging();
    // Read once, by the start-up validation; every later build uses that arm.
    let arm_file = Arc::new(config::ArmFile::new(|path| std::fs::read_to_string(path)));
    let Start::Run(mut s) = ros_node::bootstrap::start(
        DEFAULT_NAME,
        HELP,
        config::declarations(),
        config::validator(Arc::clone(&arm_file)),
    )?
    else {
        return Ok(());
    };
    let store = Arc::clone(&s.store);
    let changes = s.changes.take().expect("fresh start");
    let cfg = config::Config::build(&store, &[], &arm_file)
        .map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
    let command_qos = if cfg.lockstep {
        topics::LOCKSTEP_READER
    } else {
        topics::EffortCommandsTopic::READER_QOS
    };
    let command_sub = ros_node::topic::subscription::<topics::EffortCommandsTopic>(
        &mut s.node,
        &s.ros.remap_topic(topics::EFFORT_COMMANDS),
        command_qos,
    )?;
    let io = sim::Io {
        state_pub: ros_node::topic::counted_publisher::<topics::JointStatesTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::JOINT_STATES),
            !cfg.lockstep,
        )?,
        clock_pub: if cfg.lockstep {
            Some(ros_node::topic::counted_publisher::<topics::ClockTopic>(
                &mut s.node,
                &s.ros.remap_topic(topics::CLOCK),
                false,
            )?)
        } else {
            None
        },
        odometry_pub: ros_node::topic::counted_publisher::<topics::BaseOdometryTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::BASE_ODOMETRY),
            true,
        )?,
        end_effector_pub: ros_node::topic::counted_publisher::<topics::EndEffectorTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::END_EFFECTOR),
            true,
        )?,
        diagnostics_pub: ros_node::topic::counted_publisher::<topics::DiagnosticsTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::DIAGNOSTICS),
            true,
        )?,
    };

    let (runtime, stop) = s.spawn_services("plant_dds")?;
    let counters = Arc::new(sim::Counters::default());
    let (tx, rx) = std::sync::mpsc::sync_channel::<sim::Command>(16);
    let n = cfg.joints.len();
    anyhow::ensure!(n <= sim::MAX_JOINTS, "at most {} joints", sim::MAX_JOINTS);
    let gap_threshold_ns = sim::command_gap_threshold_ns(cfg.rate_hz);
    runtime.spawn(sim::command_task(
        command_sub,
        n,
        tx,
        Arc::clone(&counters),
        gap_threshold_ns,
    ));
    log::info!(
        "{}: {} joints {:?}, {} model, {} Hz{}",
        s.node.fully_qualified_name(),
        n,
        cfg.joints,
        cfg.gravity_mode,
        cfg.rate_hz,
        if cfg.lockstep { ", lockstep" } else { "" }
    );
    let lockstep = cfg.lockstep;
    let mut sim = sim::Sim::new(cfg, arm_file, io, counters, s.node.fully_qualified_name())?;
    let stop2 = Arc::clone(&stop);
    let handle = std::thread::Builder::new()
        .name("plant_sim".into())
        .spawn(move || {
            if lockstep {
                sim.run_lockstep(rx, changes, &store, &stop2)
            } else {
                sim.run_wall(rx, changes, &store, &stop2)
            }
        })?;
    let result = handle
        .join()
        .map_err(|_| anyhow::anyhow!("simulation thread panicked"))?;
    // The loop's endpoints are gone with its thread; then the node, the services, the
    // participant (in that order, so that each endpoint leaves the graph).
    s.shutdown(runtime);
    result
}
