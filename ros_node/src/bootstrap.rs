//! What every node of the project does before its own work: read the ROS command line and
//! environment, answer `--help` / `--parameters-markdown`, create the DDS context and the
//! node, declare the parameters (start-up overrides validated: a bad parameter file stops
//! the node with the reason), and later run the spinner and parameter services on a small
//! tokio runtime with a SIGINT/SIGTERM flag.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use ros_conventions::args::{ArgsError, RosArgs};
use ros_conventions::params::{Changes, ParamDecl, ParameterStore, Validator};
use ros2_client::{Context, Node, NodeName, NodeOptions};
use tokio::sync::mpsc::UnboundedReceiver;

use crate::discovery::{ContextError, DiscoveryConfig, DiscoveryError, build_context};
use crate::params::{Error as ParamsError, ParameterServer};

/// Why a node could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("command line: {0}")]
    Args(#[from] ArgsError),
    #[error("ROS environment: {0}")]
    Discovery(#[from] DiscoveryError),
    #[error("DDS context: {0}")]
    Context(#[from] ContextError),
    #[error("node name {namespace}/{name}: {reason}")]
    NodeName {
        namespace: String,
        name: String,
        reason: String,
    },
    #[error("creating the node: {0}")]
    Node(#[source] ros2_client::NodeCreateError),
    #[error("parameters: {0}")]
    Params(#[from] ParamsError),
    #[error("spinner: {0}")]
    Spinner(#[source] ros2_client::CreateError),
    #[error("signal handler: {0}")]
    Signal(#[from] ctrlc::Error),
    #[error("tokio runtime: {0}")]
    Runtime(#[from] std::io::Error),
}

/// A started node, before its own endpoints exist.
pub struct Started {
    pub ros: RosArgs,
    pub node: Node,
    pub store: Arc<ParameterStore>,
    /// Accepted run-time parameter changes.
    pub changes: Option<UnboundedReceiver<Changes>>,
    server: Option<ParameterServer>,
    /// The DDS participant, kept by [`Started::shutdown`] until every endpoint is gone: an
    /// endpoint dropped after its participant cannot leave the graph (RustDDS logs "Cannot
    /// remove Writer/Reader ... Disconnected" for each; it did for 15 at every exit).
    context: Context,
}

/// Either run the node, or the command line asked for something else that is done.
pub enum Start {
    Run(Box<Started>),
    /// `--help` or `--parameters-markdown` was answered.
    Done,
}

/// The log filter of our nodes when `RUST_LOG` is not set: `info` for our crates, `warn` for
/// RustDDS. RustDDS logs at `info` every time its writer-to-event-loop wake-up pipe is full
/// (`mio_source: PollEventSender.send: Resource temporarily unavailable`): at 1 kHz that was
/// ~1300 lines a second per node, formatted and written on RustDDS's event-loop thread
/// (found by profiling the controller, docs/benchmarks/2026-12-13-dds-loop-profile.md).
///
/// `ros2_client::distributions` is off: ros2-client warns "ROS_DISTRO is not set" whenever
/// no ROS environment is sourced, which a node of this project does not need;
/// [`check_ros_distro`] does that check instead, in a user's terms.
pub const DEFAULT_LOG_FILTER: &str = "info,rustdds=warn,ros2_client::distributions=off";

/// What `ROS_DISTRO` says against the distribution ros2-client was built for (its cargo
/// feature: `kilted`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RosDistroCheck {
    /// Not set: no ROS environment is sourced. Our nodes need none (they link no ROS
    /// library); the wire format is the built one.
    Unset,
    /// Set to the built distribution.
    Matches,
    /// Set to another distribution: the peers may speak another wire format (the GID
    /// size changed between Humble and Jazzy, for example).
    Differs { env: String },
}

impl RosDistroCheck {
    /// The check of `ROS_DISTRO` = `env` (`None`: unset) against `built`.
    pub fn of(env: Option<&str>, built: &str) -> Self {
        match env {
            None | Some("") => RosDistroCheck::Unset,
            Some(d) if d == built => RosDistroCheck::Matches,
            Some(d) => RosDistroCheck::Differs { env: d.to_string() },
        }
    }
}

/// Check `ROS_DISTRO` against ros2-client's build and log it: `info` when it is unset or
/// matches, `warn` when it names another distribution.
pub fn check_ros_distro() -> RosDistroCheck {
    let built = ros2_client::COMPILED_ROS_DISTRO.as_str();
    let env = std::env::var("ROS_DISTRO").ok();
    let check = RosDistroCheck::of(env.as_deref(), built);
    match &check {
        RosDistroCheck::Unset => log::info!(
            "ROS_DISTRO is not set (no ROS environment sourced; none is needed): speaking ROS 2 {built}"
        ),
        RosDistroCheck::Matches => log::info!("ROS_DISTRO={built}, as built"),
        RosDistroCheck::Differs { env } => log::warn!(
            "ROS_DISTRO={env}, but this node was built for ROS 2 {built}: peers of {env} may not \
             understand it (rebuild with ros2-client's `{env}` feature)"
        ),
    }
    check
}

/// Initialises `env_logger` with [`DEFAULT_LOG_FILTER`] unless `RUST_LOG` says otherwise.
pub fn init_logging() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(DEFAULT_LOG_FILTER))
        .init();
}

/// Parse `std::env::args()`, answer `--help` (prints `help`), `--parameters-markdown` and
/// `--parameters-yaml` (a parameter file with every default),
/// create the context from `ROS_DOMAIN_ID` / `ROS_AUTOMATIC_DISCOVERY_RANGE` /
/// `ROS_LOCALHOST_ONLY` (ros2-client reads none of them), the node (name and namespace
/// after `-r __node:=` / `-r __ns:=`) and its parameter server over `decls`.
pub fn start(
    default_name: &str,
    help: &str,
    decls: Vec<ParamDecl>,
    validator: Validator,
) -> Result<Start, StartError> {
    let argv: Vec<String> = std::env::args().collect();
    let ros = RosArgs::parse(&argv, default_name, "/")?;
    let own = |flag: &str| ros.node_args.iter().skip(1).any(|a| a == flag);
    if own("--parameters-markdown") {
        print!("{}", ros_conventions::params::markdown_table(&decls));
        return Ok(Start::Done);
    }
    if own("--parameters-yaml") {
        print!(
            "{}",
            ros_conventions::params::params_yaml(default_name, &decls)
        );
        return Ok(Start::Done);
    }
    if own("--help") || own("-h") {
        println!("{help}");
        return Ok(Start::Done);
    }
    check_ros_distro();
    let discovery = DiscoveryConfig::from_process_env()?;
    let context = build_context(&discovery)?;
    let name = ros
        .node_name
        .clone()
        .unwrap_or_else(|| default_name.to_string());
    let namespace = ros.namespace.clone().unwrap_or_else(|| "/".to_string());
    let node_name = NodeName::new(&namespace, &name).map_err(|e| StartError::NodeName {
        namespace: namespace.clone(),
        name: name.clone(),
        reason: format!("{e:?}"),
    })?;
    let mut node = context
        .new_node(
            node_name,
            // Our own parameter services replace ros2-client's (which cannot describe).
            NodeOptions::new()
                .enable_rosout(true)
                .start_parameter_services(false),
        )
        .map_err(StartError::Node)?;
    let overrides = ros.params.clone();
    let (server, changes) = ParameterServer::new(&mut node, decls, overrides, validator)?;
    Ok(Start::Run(Box::new(Started {
        ros,
        node,
        store: server.store(),
        changes: Some(changes),
        server: Some(server),
        context,
    })))
}

impl Started {
    /// Leave the graph cleanly, with the participant running until the end: drop the node
    /// (its endpoints leave the graph; it tells the spinner to stop), then stop `runtime`
    /// (the parameter services and the tasks holding subscriptions), then the participant.
    /// Call after the loop's own publishers and subscriptions are dropped.
    pub fn shutdown(self, runtime: tokio::runtime::Runtime) {
        let participant = self.context.clone();
        drop(self);
        runtime.shutdown_timeout(std::time::Duration::from_millis(500));
        drop(participant);
    }

    /// The topic name after `-r from:=to` remapping.
    pub fn topic(&self, name: &str) -> String {
        self.ros.remap_topic(name)
    }

    /// Install the SIGINT/SIGTERM handler (sets the returned flag) and start a one-worker
    /// tokio runtime running the DDS spinner and the parameter services. Call after the
    /// node's endpoints are created; drop the node before the runtime when done.
    pub fn spawn_services(
        &mut self,
        thread_name: &str,
    ) -> Result<(tokio::runtime::Runtime, Arc<AtomicBool>), StartError> {
        let stop = Arc::new(AtomicBool::new(false));
        {
            let stop = Arc::clone(&stop);
            ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))?;
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .thread_name(thread_name)
            .build()?;
        runtime.spawn(self.node.spinner().map_err(StartError::Spinner)?.spin());
        if let Some(server) = self.server.take() {
            runtime.spawn(server.serve());
        }
        Ok((runtime, stop))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unset or empty is "no ROS environment", not a mismatch; only another name differs.
    #[test]
    fn ros_distro_unset_is_not_a_mismatch_and_another_name_is() {
        assert_eq!(RosDistroCheck::of(None, "kilted"), RosDistroCheck::Unset);
        assert_eq!(
            RosDistroCheck::of(Some(""), "kilted"),
            RosDistroCheck::Unset
        );
        assert_eq!(
            RosDistroCheck::of(Some("kilted"), "kilted"),
            RosDistroCheck::Matches
        );
        assert_eq!(
            RosDistroCheck::of(Some("humble"), "kilted"),
            RosDistroCheck::Differs {
                env: "humble".into()
            }
        );
    }

    /// The default filter silences exactly ros2-client's distro check, nothing else of it.
    #[test]
    fn default_log_filter_replaces_only_ros2_clients_distro_check() {
        let parts: Vec<&str> = DEFAULT_LOG_FILTER.split(',').collect();
        assert!(parts.contains(&"ros2_client::distributions=off"));
        assert!(!parts.iter().any(|p| p.starts_with("ros2_client=")));
    }
}
