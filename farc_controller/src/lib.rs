//! farc_controller
