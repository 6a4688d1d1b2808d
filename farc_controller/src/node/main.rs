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

mod config;
mod control;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context as _, Result};
use config::{Config, declarations, validator};
use msgs::topics::{self, Topic};
use ros_node::args::RosArgs;
use ros_node::params::ParameterServer;
use ros2_client::{NodeName, NodeOptions, ParameterValue};

const DEFAULT_NAME: &str = "farc_controller";

fn main() -> Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let argv: Vec<String> = std::env::args().collect();
    let ros = RosArgs::parse(&argv, DEFAULT_NAME, "/").context("command line")?;
    if ros
        .node_args
        .iter()
        .skip(1)
        .any(|a| a == "--parameters-markdown")
    {
        print!("{}", ros_node::params::markdown_table(&declarations()));
        return Ok(());
    }
    if ros
        .node_args
        .iter()
        .skip(1)
        .any(|a| a == "--help" || a == "-h")
    {
        println!(
            "farc_controller: the FARC control node.\nUsage: farc_controller [--ros-args -p name:=value --params-file FILE -r from:=to]\nParameters: see README (ROS 2 interface), --parameters-markdown, or `ros2 param describe`."
        );
        return Ok(());
    }
    // ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_LOCALHOST_ONLY (ros2-client reads none).
    let discovery =
        ros_node::discovery::DiscoveryConfig::from_process_env().context("ROS environment")?;
    let context = ros_node::discovery::build_context(&discovery).context("DDS context")?;
    let name = ros
        .node_name
        .clone()
        .unwrap_or_else(|| DEFAULT_NAME.to_string());
    let ns = ros.namespace.clone().unwrap_or_else(|| "/".to_string());
    let mut node = context
        .new_node(
            NodeName::new(&ns, &name)
                .map_err(|e| anyhow::anyhow!("node name {ns}/{name}: {e:?}"))?,
            NodeOptions::new()
                .enable_rosout(true)
                .start_parameter_services(false),
        )
        .context("creating the node")?;
    let overrides: Vec<(String, ParameterValue)> = ros
        .params
        .iter()
        .map(|(k, v)| (k.clone(), v.clone().into()))
        .collect();
    let (server, changes) = ParameterServer::new(&mut node, declarations(), overrides, validator())
        .context("parameters")?;
    let store = server.store();
    let cfg =
        Config::from_source(store.as_ref()).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;

    let remap = |t: &str| ros.remap_topic(t);
    let state_qos = if cfg.use_sim_time {
        topics::LOCKSTEP_READER
    } else {
        topics::JointStatesTopic::READER_QOS
    };
    let subs = control::Subs {
        state_sub: ros_node::topic::subscription::<topics::JointStatesTopic>(
            &mut node,
            &remap(topics::JOINT_STATES),
            state_qos,
        )?,
        clock_sub: if cfg.use_sim_time {
            Some(ros_node::topic::subscription::<topics::ClockTopic>(
                &mut node,
                &remap(topics::CLOCK),
                topics::ClockTopic::READER_QOS,
            )?)
        } else {
            None
        },
    };
    let io = control::Io {
        command_pub: ros_node::topic::publisher::<topics::EffortCommandsTopic>(
            &mut node,
            &remap(topics::EFFORT_COMMANDS),
            true,
        )?,
        reference_pub: ros_node::topic::publisher::<topics::ReferenceTopic>(
            &mut node,
            &remap(topics::REFERENCE),
            true,
        )?,
        error_pub: ros_node::topic::publisher::<topics::TrackingErrorTopic>(
            &mut node,
            &remap(topics::TRACKING_ERROR),
            true,
        )?,
        diagnostics_pub: ros_node::topic::publisher::<topics::DiagnosticsTopic>(
            &mut node,
            &remap(topics::DIAGNOSTICS),
            true,
        )?,
    };

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("signal handler")?;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .thread_name("farc_dds")
        .build()?;
    runtime.spawn(node.spinner().context("spinner")?.spin());
    runtime.spawn(server.serve());
    log::info!(
        "{}: {} joints {:?}, {} at {} Hz{}",
        node.fully_qualified_name(),
        cfg.joints.len(),
        cfg.joints,
        match cfg.controller {
            config::ControllerKind::Farc => "FARC",
            config::ControllerKind::Pd => "PD",
        },
        cfg.rate_hz,
        if cfg.use_sim_time { ", sim time" } else { "" }
    );
    let hardware_id = node.fully_qualified_name();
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
    // Leave the graph cleanly: drop the node (and its endpoints) before the runtime.
    drop(node);
    runtime.shutdown_timeout(std::time::Duration::from_millis(500));
    result
}
