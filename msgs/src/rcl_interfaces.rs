//! `rcl_interfaces` messages: the parameter event every node publishes on
//! `/parameter_events` when a parameter changes. Read back from bags (the
//! ground/space switch is the plant's `gravity_mode` event); the nodes' own
//! parameter server writes ros2-client's equivalent `raw` types.

use serde::{Deserialize, Serialize};

use crate::Time;

/// `rcl_interfaces/msg/ParameterType` values, the `type` field of [`ParameterValue`].
pub mod parameter_type {
    /// Unset / deleted.
    pub const NOT_SET: u8 = 0;
    /// `bool_value`.
    pub const BOOL: u8 = 1;
    /// `integer_value`.
    pub const INTEGER: u8 = 2;
    /// `double_value`.
    pub const DOUBLE: u8 = 3;
    /// `string_value`.
    pub const STRING: u8 = 4;
    /// `byte_array_value`.
    pub const BYTE_ARRAY: u8 = 5;
    /// `bool_array_value`.
    pub const BOOL_ARRAY: u8 = 6;
    /// `integer_array_value`.
    pub const INTEGER_ARRAY: u8 = 7;
    /// `double_array_value`.
    pub const DOUBLE_ARRAY: u8 = 8;
    /// `string_array_value`.
    pub const STRING_ARRAY: u8 = 9;
}

/// `rcl_interfaces/msg/ParameterValue`: a tagged union; only the field named
/// by `type_` is meaningful.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct ParameterValue {
    /// Which field holds the value ([`parameter_type`]).
    pub type_: u8,
    /// Value when `type_` is `BOOL`.
    pub bool_value: bool,
    /// Value when `type_` is `INTEGER`.
    pub integer_value: i64,
    /// Value when `type_` is `DOUBLE`.
    pub double_value: f64,
    /// Value when `type_` is `STRING`.
    pub string_value: String,
    /// Value when `type_` is `BYTE_ARRAY`.
    pub byte_array_value: Vec<u8>,
    /// Value when `type_` is `BOOL_ARRAY`.
    pub bool_array_value: Vec<bool>,
    /// Value when `type_` is `INTEGER_ARRAY`.
    pub integer_array_value: Vec<i64>,
    /// Value when `type_` is `DOUBLE_ARRAY`.
    pub double_array_value: Vec<f64>,
    /// Value when `type_` is `STRING_ARRAY`.
    pub string_array_value: Vec<String>,
}
crate::ros_message!(ParameterValue, "rcl_interfaces", "ParameterValue");

impl ParameterValue {
    /// A string value.
    pub fn string(s: impl Into<String>) -> ParameterValue {
        ParameterValue {
            type_: parameter_type::STRING,
            string_value: s.into(),
            ..Default::default()
        }
    }

    /// The string, if this is a string value.
    pub fn as_str(&self) -> Option<&str> {
        (self.type_ == parameter_type::STRING).then_some(self.string_value.as_str())
    }
}

/// `rcl_interfaces/msg/Parameter`: a name and its value.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Parameter {
    /// Parameter name, e.g. `"gravity_mode"`.
    pub name: String,
    /// Its value.
    pub value: ParameterValue,
}
crate::ros_message!(Parameter, "rcl_interfaces", "Parameter");

/// `rcl_interfaces/msg/ParameterEvent`: the parameters a node added, changed or
/// deleted at one time.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct ParameterEvent {
    /// When the change happened, on the node's clock.
    pub stamp: Time,
    /// Fully qualified name of the node, e.g. `"/plant_sim"`.
    pub node: String,
    /// Parameters declared by this change.
    pub new_parameters: Vec<Parameter>,
    /// Parameters whose value changed.
    pub changed_parameters: Vec<Parameter>,
    /// Parameters removed.
    pub deleted_parameters: Vec<Parameter>,
}
crate::ros_message!(ParameterEvent, "rcl_interfaces", "ParameterEvent");
