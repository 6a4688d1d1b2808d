//! The ROS 2 node shell shared by the `plant_sim` and `farc_controller` nodes. Everything
//! here is middleware plumbing; the maths lives in the pure crates, and the pure half of the
//! shell in `ros_conventions`: the ROS 2 command line and parameter files, the discovery
//! environment, parameter declarations and their store, joint matching, loop timing,
//! scheduler accounting, stream continuity, write and memory counters.
//!
//! - [`bootstrap`]: the start-up every node shares (command line, context, node, parameters,
//!   spinner, signals).
//! - [`discovery`]: the DDS participant and ros2-client `Context` for the discovery settings
//!   of the ROS 2 environment (resolved by `ros_conventions::discovery`, re-exported here).
//! - [`params`]: the parameter services (`rcl_interfaces`) and `/parameter_events` over a
//!   `ros_conventions::params::ParameterStore`, and the value conversions at that boundary.
//! - [`topic`]: publishers and subscriptions of the project's topics with their QoS.
//! - [`realtime`]: opt-in real-time settings of a loop thread (`FARC_RT_PRIORITY`, `FARC_CPU`,
//!   `FARC_LOCK_MEMORY`).

pub mod bootstrap;
pub mod discovery;
pub mod params;
pub mod realtime;
pub mod topic;
