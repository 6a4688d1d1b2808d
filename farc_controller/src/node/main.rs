//! `farc_controller` ROS 2 node: subscribes to `/joint_states`, runs the FARC law (or the
//! PD baseline) at a fixed rate on its own thread, publishes `/effort_controller/commands`
//! (`std_msgs/Float64MultiArray`, `data[i]` for `joints[i]`), the reference, the tracking
//! error and `/diagnostics`.
//!
//! Threads: a tokio runtime runs the DDS spinner, the parameter services and the
//! subscriptions; the control loop runs on its own thread, sleeps to absolute deadlines and
//! takes the latest state from a wait-free triple buffer (the subscriber never holds a lock
//! the loop could wait on).
//!
//! Behaviour on bad or missing input (each tested in `tests/python`):
//! - a JointState with a missing joint, arrays of the wrong length or a non-finite value is
//!   dropped, counted in diagnostics and warned about at most once a second;
//! - no state yet, or state older than `state_timeout` (by receive time): zero torque is
//!   published and diagnostics say `stale`; control resumes when fresh state arrives;
//! - the law never publishes a non-finite torque: if a step fails, zero torque is sent and
//!   the failure counted;
//! - SIGINT/SIGTERM: a final zero command is published, then the node leaves the graph.

#[cfg(test)]
mod alloc_test;
use farc_controller::node_params as config;
mod control;

use std::sync::Arc;

use anyhow::Result;
use config::{Config, declarations, validator};
use msgs::topics::{self, Topic};
use ros_node::bootstrap::Start;

const DEFAULT_NAME: &str = "farc_controller";

const HELP: &str = "farc_controller: the FARC control node.\nUsage: farc_controller [--ros-args -p name:=value --params-file FILE -r from:=to]\nParameters: see README (ROS 2 interface), --parameters-markdown, or `ros2 param describe`.\nDiagnostics: docs/diagnostics.md, or --diagnostics-markdown.";

fn main() -> Result<()> {
    ros_node::bootstrap::init_logging();
    if std::env::args()
        .skip(1)
        .any(|a| a == "--diagnostics-markdown")
    {
        print!(
            "{}",
            farc_controller::diagnostics::ControlDiagnostics::markdown_table()
        );
        return Ok(());
    }
    let Start::Run(mut s) =
        ros_node::bootstrap::start(DEFAULT_NAME, HELP, declarations(), validator())?
    else {
        return Ok(());
    };
    let store = Arc::clone(&s.store);
    let changes = s.changes.take().expect("fresh start");
    let cfg =
        Config::from_source(store.as_ref()).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;

    let state_qos = if cfg.use_sim_time {
        topics::LOCKSTEP_READER
    } else {
        topics::JointStatesTopic::READER_QOS
    };
    let subs = control::Subs {
        state_sub: ros_node::topic::subscription::<topics::JointStatesTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::JOINT_STATES),
            state_qos,
        )?,
        clock_sub: if cfg.use_sim_time {
            Some(ros_node::topic::subscription::<topics::ClockTopic>(
                &mut s.node,
                &s.ros.remap_topic(topics::CLOCK),
                topics::ClockTopic::READER_QOS,
            )?)
        } else {
            None
        },
    };
    let io = control::Io {
        command_pub: ros_node::topic::counted_publisher_as::<
            topics::EffortCommandsTopic,
            control::CommandMsg,
        >(
            &mut s.node,
            &s.ros.remap_topic(topics::EFFORT_COMMANDS),
            true,
        )?,
        reference_pub: ros_node::topic::counted_publisher_as::<
            topics::ReferenceTopic,
            control::MonitorMsg,
        >(&mut s.node, &s.ros.remap_topic(topics::REFERENCE), true)?,
        error_pub: ros_node::topic::counted_publisher_as::<
            topics::TrackingErrorTopic,
            control::MonitorMsg,
        >(
            &mut s.node,
            &s.ros.remap_topic(topics::TRACKING_ERROR),
            true,
        )?,
        diagnostics_pub: ros_node::topic::counted_publisher::<topics::DiagnosticsTopic>(
            &mut s.node,
            &s.ros.remap_topic(topics::DIAGNOSTICS),
            true,
        )?,
    };

    let (runtime, stop) = s.spawn_services("farc_dds")?;
    log::info!(
        "{}: {} joints {:?}, {} at {} Hz{}",
        s.node.fully_qualified_name(),
        cfg.joints.len(),
        cfg.joints,
        match cfg.controller {
            config::ControllerKind::Farc => "FARC",
            config::ControllerKind::FarcPrinted => "FARC (as printed)",
            config::ControllerKind::FarcLearning => "FARC (learning)",
            config::ControllerKind::Pd => "PD",
        },
        cfg.rate_hz,
        if cfg.use_sim_time { ", sim time" } else { "" }
    );
    let hardware_id = s.node.fully_qualified_name();
    let result = control::run(
        cfg,
        subs,
        io,
        store,
        changes,
        &runtime,
        Arc::clone(&stop),
        hardware_id,
    );
    // The loop's endpoints are gone with its thread; then the node, the services, the
    // participant (in that order, so that each endpoint leaves the graph).
    s.shutdown(runtime);
    result
}
