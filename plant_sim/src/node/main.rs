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

mod config;
mod sim;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context as _, Result};
use msgs::topics::{self, Topic};
use ros_node::args::RosArgs;
use ros_node::params::ParameterServer;
use ros2_client::{NodeName, NodeOptions, ParameterValue};

const DEFAULT_NAME: &str = "plant_sim";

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
        print!(
            "{}",
            ros_node::params::markdown_table(&config::declarations())
        );
        return Ok(());
    }
    if ros
        .node_args
        .iter()
        .skip(1)
        .any(|a| a == "--help" || a == "-h")
    {
        println!(
            "plant_sim: the simulated arm.\nUsage: plant_sim [--ros-args -p name:=value --params-file FILE -r from:=to]\nParameters: see README (ROS 2 interface), --parameters-markdown, or `ros2 param describe`."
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
    let (server, changes) = ParameterServer::new(
        &mut node,
        config::declarations(),
        overrides,
        config::validator(),
    )
    .context("parameters")?;
    let store = server.store();
    let cfg = config::Config::build(&store, &[]).map_err(|e| anyhow::anyhow!("parameters: {e}"))?;
    let remap = |t: &str| ros.remap_topic(t);
    let command_qos = if cfg.lockstep {
        topics::LOCKSTEP_READER
    } else {
        topics::EffortCommandsTopic::READER_QOS
    };
    let command_sub = ros_node::topic::subscription::<topics::EffortCommandsTopic>(
        &mut node,
        &remap(topics::EFFORT_COMMANDS),
        command_qos,
    )?;
    let io = sim::Io {
        state_pub: ros_node::topic::publisher::<topics::JointStatesTopic>(
            &mut node,
            &remap(topics::JOINT_STATES),
            !cfg.lockstep,
        )?,
        clock_pub: if cfg.lockstep {
            Some(ros_node::topic::publisher::<topics::ClockTopic>(
                &mut node,
                &remap(topics::CLOCK),
                false,
            )?)
        } else {
            None
        },
        odometry_pub: ros_node::topic::publisher::<topics::BaseOdometryTopic>(
            &mut node,
            &remap(topics::BASE_ODOMETRY),
            true,
        )?,
        end_effector_pub: ros_node::topic::publisher::<topics::EndEffectorTopic>(
            &mut node,
            &remap(topics::END_EFFECTOR),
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
        .thread_name("plant_dds")
        .build()?;
    runtime.spawn(node.spinner().context("spinner")?.spin());
    runtime.spawn(server.serve());
    let counters = Arc::new(sim::Counters::default());
    let (tx, rx) = std::sync::mpsc::sync_channel::<sim::Command>(16);
    let n = cfg.joints.len();
    anyhow::ensure!(n <= sim::MAX_JOINTS, "at most {} joints", sim::MAX_JOINTS);
    runtime.spawn(sim::command_task(command_sub, n, tx, Arc::clone(&counters)));
    log::info!(
        "{}: {} joints {:?}, {} model, {} Hz{}",
        node.fully_qualified_name(),
        n,
        cfg.joints,
        cfg.gravity_mode,
        cfg.rate_hz,
        if cfg.lockstep { ", lockstep" } else { "" }
    );
    let lockstep = cfg.lockstep;
    let mut sim = sim::Sim::new(cfg, io, counters, node.fully_qualified_name())?;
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
    drop(node);
    runtime.shutdown_timeout(std::time::Duration::from_millis(500));
    result
}
