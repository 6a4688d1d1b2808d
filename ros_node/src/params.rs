//! Declared parameters served over rcl_interfaces (being written).
