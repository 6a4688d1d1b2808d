//! The pure half of the ROS 2 node shell shared by the `plant_sim` and `farc_controller`
//! nodes: ROS 2 conventions (command line, parameter files, discovery environment,
//! parameter declarations and their rules) and the node-side bookkeeping that need no
//! middleware. No
//! ros2-client, RustDDS, tokio or mio here; the DDS side lives in `ros_node`, which builds on
//! this crate.
//!
//! - [`args`]: ROS 2 command-line conventions (`--ros-args -p`, `--params-file`, `-r`) and
//!   parameter files.
//! - [`discovery`]: DDS discovery settings from the ROS 2 environment (`ROS_DOMAIN_ID`,
//!   `ROS_AUTOMATIC_DISCOVERY_RANGE`, `ROS_STATIC_PEERS`, `ROS_LOCALHOST_ONLY`), as rcl reads them.
//! - [`params`]: parameter declarations with descriptors, the [`declare_parameters!`] table,
//!   the rules of a set and the store of current values; [`params::Value`], the one
//!   parameter value type.
//! - [`joints`]: JointState matched by joint name, command checks, throttled warnings.
//! - [`memory`]: resident memory and heap bytes in use, for `/diagnostics`.
//! - [`timing`]: absolute-deadline loop timer with overrun and periodicity statistics.
//! - [`sched`]: where a late iteration's time went (on CPU, run queue, blocked, taken outside).
//! - [`stream`]: continuity of an input stream (samples lost by sequence number, gaps in time).
//! - [`writes`]: failed writes by topic and reason.

pub mod args;
pub mod discovery;
pub mod joints;
pub mod memory;
pub mod params;
pub mod sched;
pub mod stream;
pub mod timing;
pub mod writes;
