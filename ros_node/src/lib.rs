//! The ROS 2 node shell shared by the `plant_sim` and `farc_controller` nodes. Everything
//! here is middleware plumbing; the maths lives in the pure crates.
//!
//! - [`args`]: ROS 2 command-line conventions (`--ros-args -p`, `--params-file`, `-r`) and
//!   parameter files.
//! - [`bootstrap`]: the start-up every node shares (command line, context, node, parameters,
//!   spinner, signals).
//! - [`params`]: declared parameters with descriptors, served over the `rcl_interfaces`
//!   services.
//! - [`joints`]: JointState matched by joint name, command checks, throttled warnings.
//! - [`memory`]: resident memory and heap bytes in use, for `/diagnostics`.
//! - [`topic`]: publishers and subscriptions of the project's topics with their QoS.
//! - [`timing`]: absolute-deadline loop timer with overrun and periodicity statistics.
//! - [`realtime`]: opt-in real-time settings of a loop thread (`FARC_RT_PRIORITY`, `FARC_CPU`,
//!   `FARC_LOCK_MEMORY`).
//! - [`sched`]: where a late iteration's time went (on CPU, run queue, blocked, taken outside).
//! - [`stream`]: continuity of an input stream (samples lost by sequence number, gaps in time).
//! - [`writes`]: failed writes by topic and reason.

pub mod args;
pub mod bootstrap;
pub mod discovery;
pub mod joints;
pub mod memory;
pub mod params;
pub mod realtime;
pub mod sched;
pub mod stream;
pub mod timing;
pub mod topic;
pub mod writes;
