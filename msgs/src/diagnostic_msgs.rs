//! `diagnostic_msgs` messages, published on `/diagnostics` and read by
//! `diagnostic_aggregator`, `rqt_runtime_monitor` or a test.

use serde::{Deserialize, Serialize};

use crate::Header;

/// `diagnostic_msgs/msg/KeyValue`: one named value of a status, e.g.
/// `("overruns", "3")`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct KeyValue {
    /// What the value is; include the unit where there is one
    /// (`"period_us"`).
    pub key: String,
    /// The value, formatted as text.
    pub value: String,
}
crate::ros_message!(KeyValue, "diagnostic_msgs", "KeyValue");

impl KeyValue {
    /// `KeyValue { key, value }`.
    pub fn new(key: impl Into<String>, value: impl Into<String>) -> KeyValue {
        KeyValue {
            key: key.into(),
            value: value.into(),
        }
    }
}

/// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct DiagnosticStatus {
    /// Severity: one of [`DiagnosticStatus::OK`], [`DiagnosticStatus::WARN`],
    /// [`DiagnosticStatus::ERROR`], [`DiagnosticStatus::STALE`] (`.msg` type
    /// `byte`, one octet on the wire).
    pub level: u8,
    /// Component name, conventionally `"node_name: component"`.
    pub name: String,
    /// Human-readable summary of the state.
    pub message: String,
    /// Hardware the component runs on or monitors; empty if none.
    pub hardware_id: String,
    /// Named values backing the summary.
    pub values: Vec<KeyValue>,
}
crate::ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus");

impl DiagnosticStatus {
    /// Level: the component works as intended.
    pub const OK: u8 = 0;
    /// Level: the component works, but something needs attention.
    pub const WARN: u8 = 1;
    /// Level: the component does not work as intended.
    pub const ERROR: u8 = 2;
    /// Level: no recent information about the component.
    pub const STALE: u8 = 3;

    /// Status with the given level, name and message, no hardware id and no
    /// values.
    pub fn new(level: u8, name: impl Into<String>, message: impl Into<String>) -> DiagnosticStatus {
        DiagnosticStatus {
            level,
            name: name.into(),
            message: message.into(),
            hardware_id: String::new(),
            values: Vec::new(),
        }
    }
}

/// `diagnostic_msgs/msg/DiagnosticArray`: the statuses one node reports at
/// one time.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct DiagnosticArray {
    /// Stamp of the report; `frame_id` is empty.
    pub header: Header,
    /// One entry per component.
    pub status: Vec<DiagnosticStatus>,
}
crate::ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");
