//! `rosgraph_msgs` messages.

use serde::{Deserialize, Serialize};

use crate::Time;

/// `rosgraph_msgs/msg/Clock`: the current simulated time, published on
/// `/clock` for nodes running with `use_sim_time = true`.
///
/// Note: ros2-client's own `use_sim_time` support subscribes `/clock` typed
/// `builtin_interfaces/msg/Time` and does not follow a `rosgraph_msgs/Clock`
/// publisher; subscribe to this type yourself.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Clock {
    /// Simulated time since the start of the simulation.
    pub clock: Time,
}
crate::ros_message!(Clock, "rosgraph_msgs", "Clock");

impl Clock {
    /// Clock at `nanos` ns of sim time (see [`Time::from_nanos`]).
    ///
    /// # Panics
    /// As [`Time::from_nanos`].
    pub fn from_nanos(nanos: i64) -> Clock {
        Clock {
            clock: Time::from_nanos(nanos),
        }
    }
}
