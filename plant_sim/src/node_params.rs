//! The plant node's parameters: one declaration table (name, type, default, range,
//! read-only flag, description) and the typed, validated configuration built from it; the
//! node, its parameter file and the README table are generated from it.
//!
//! No I/O here: the arm file is read by the reader the node gives [`ArmFile::new`].

use crate::{ArmParams, Mode, PAPER_CIRCLE_START_Q, PAPER_CIRCLE_START_QD, defaults};
use ros_conventions::params::Value as V;
use ros_conventions::params::{ParamDecl, ParameterStore, Validator};
use std::sync::{Arc, Mutex};

/// The typed configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub gravity_mode: Mode,
    pub rate_hz: u32,
    pub max_substep_s: f64,
    pub joints: Vec<String>,
    pub arm: ArmParams,
    pub initial_positions: Vec<f64>,
    pub initial_velocities: Vec<f64>,
    pub command_timeout_s: f64,
    pub lockstep: bool,
    pub wait_for_first_command: bool,
    pub publish_odometry: bool,
    pub publish_end_effector: bool,
    pub aux_every: u32,
    pub diagnostics_period_s: f64,
    pub max_joint_velocity: f64,
}

ros_conventions::declare_parameters! {
    /// The plant node's parameters as declared (names, types, defaults, ranges,
    /// descriptions: the only place they are spelled), read as typed values; [`Config`]
    /// is built and validated from them.
    pub struct Params, mod names {
        gravity_mode: String = (
            "gravity_mode",
            Mode::Ground.to_string(),
            "Dynamic model: ground (fixed base, gravity, Eq. 1) or space (free-floating base, no gravity, Eq. 5). Ground to space keeps q, qd and releases the base at rest; space to ground clamps the base where it is.",
        )
        .constraints("one of: ground, space");
        rate_hz: i64 = ("rate_hz", defaults::RATE_HZ.into(), "Joint-state publication rate [Hz] (in lockstep: the period each command advances).")
            .integer_range(1, 20_000, 0)
            .read_only();
        max_substep: f64 = (
            "max_substep",
            defaults::MAX_SUBSTEP_S,
            "Longest RK4 step [s]; the plant integrates up to each command arrival and each publication in steps no longer than this.",
        )
        .float_range(1e-6, 0.01, 0.0);
        joints: Vec<String> = (
            "joints",
            defaults::joint_names(2),
            "Joint names, base to tip; data[i] of a command is the torque for joints[i].",
        )
        .read_only();
        arm_file: String = (
            "arm_file",
            String::new(),
            "Arm parameters (TOML, format of plant_sim/config/paper_arm.toml); empty = the paper's Table 1 arm.",
        )
        .read_only();
        gravity: Vec<f64> = ("gravity", ArmParams::paper().gravity.to_vec(), "Gravity of the ground model in the inertial frame [m/s^2]; overrides the arm file.")
            .read_only();
        initial_positions: Vec<f64> = (
            "initial_positions",
            PAPER_CIRCLE_START_Q.to_vec(),
            "Initial joint angles [rad] (default: the start of the Table 2 circle).",
        )
        .read_only();
        initial_velocities: Vec<f64> = (
            "initial_velocities",
            PAPER_CIRCLE_START_QD.to_vec(),
            "Initial joint rates [rad/s] (default: the start of the Table 2 circle).",
        )
        .read_only();
        command_timeout: f64 = (
            "command_timeout",
            defaults::COMMAND_TIMEOUT_S,
            "Apply zero torque when no valid command arrived for this long [s] (wall time; not in lockstep).",
        )
        .float_range(1e-4, 3600.0, 0.0);
        lockstep: bool = (
            "lockstep",
            false,
            "Simulate in lockstep: publish /clock and the state, wait for one command, advance exactly one period.",
        )
        .read_only();
        wait_for_first_command: bool = (
            "wait_for_first_command",
            true,
            "Hold the arm at its initial state (simulated time frozen) until the first valid command arrives, as brakes released when a controller starts.",
        )
        .read_only();
        publish_odometry: bool = ("publish_odometry", true, "Publish the base pose and twist (nav_msgs/Odometry) in the space model.");
        publish_end_effector: bool = ("publish_end_effector", true, "Publish the end-effector position (geometry_msgs/PointStamped, arm base frame).");
        aux_every: i64 = ("aux_every", defaults::AUX_EVERY.into(), "Publish odometry and end effector every this many state publications.")
            .integer_range(1, 100_000, 0);
        diagnostics_period: f64 = ("diagnostics_period", defaults::DIAGNOSTICS_PERIOD_S, "Period of /diagnostics [s] (wall time).").float_range(0.01, 3600.0, 0.0);
        max_joint_velocity: f64 = (
            "max_joint_velocity",
            defaults::MAX_JOINT_VELOCITY_RAD_S,
            "A joint rate beyond this [rad/s] means the closed loop has diverged: the simulation stops the arm (all rates zero, angles wrapped to (-pi, pi]) and reports it in diagnostics, so that a controller can recover.",
        )
        .float_range(1e-3, 1e6, 0.0);
        use_sim_time: bool = (
            "use_sim_time",
            false,
            "Accepted for launch-file compatibility (rclcpp nodes all declare it) and ignored: the plant is the clock source.",
        )
        .read_only();
    }
}

/// The declaration table ([`Params`]).
pub fn declarations() -> Vec<ParamDecl> {
    Params::declarations()
}

/// `v` as a count, or an error naming the parameter.
fn count(name: &str, v: i64) -> Result<u32, String> {
    u32::try_from(v).map_err(|_| format!("parameter '{name}' out of range"))
}

/// The arm file, read and parsed once. `arm_file` is read-only, so the path given at start-up
/// is the only one the node sees; every later build (a parameter set, the simulation's
/// reconfiguration after it) uses the arm read then, whatever has become of the file since
/// (deleted or edited, it neither refuses a `gravity_mode` switch nor changes the model).
pub struct ArmFile {
    reader: fn(&str) -> std::io::Result<String>,
    read: Mutex<Option<(String, ArmParams)>>,
}

impl std::fmt::Debug for ArmFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArmFile").field("read", &self.read).finish()
    }
}

impl ArmFile {
    /// An arm file read through `reader` (the node gives `std::fs::read_to_string`).
    pub fn new(reader: fn(&str) -> std::io::Result<String>) -> Self {
        ArmFile {
            reader,
            read: Mutex::new(None),
        }
    }

    /// The arm of `path` (the paper's Table 1 arm for an empty path), read on the first call
    /// for that path; an error (unreadable, invalid) is not remembered.
    pub fn load(&self, path: &str) -> Result<ArmParams, String> {
        if path.is_empty() {
            return Ok(ArmParams::paper());
        }
        let mut read = self.read.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((p, arm)) = read.as_ref()
            && p == path
        {
            return Ok(arm.clone());
        }
        let text = (self.reader)(path).map_err(|e| format!("arm_file '{path}': {e}"))?;
        let arm = ArmParams::from_toml_str(&text).map_err(|e| format!("arm_file '{path}': {e}"))?;
        *read = Some((path.to_string(), arm.clone()));
        Ok(arm)
    }
}

impl Config {
    /// Build and validate the configuration from the store with `changes` on top; the arm
    /// comes from `arm_file` (read once).
    pub fn build(
        store: &ParameterStore,
        changes: &[(String, V)],
        arm_file: &ArmFile,
    ) -> Result<Config, String> {
        let p = Params::read(&|name| store.get_after(changes, name))?;
        let gravity_mode: Mode = p.gravity_mode.parse().map_err(|_: crate::PlantError| {
            format!(
                "gravity_mode must be 'ground' or 'space', got '{}'",
                p.gravity_mode
            )
        })?;
        let joints = p.joints;
        let mut arm = arm_file.load(&p.arm_file)?;
        let gravity = p.gravity;
        if gravity.len() != 2 {
            return Err(format!(
                "parameter 'gravity' needs 2 values [gx, gy], got {}",
                gravity.len()
            ));
        }
        arm.gravity = [gravity[0], gravity[1]];
        arm.validate().map_err(|e| e.to_string())?;
        let n = arm.n();
        if joints.len() != n {
            return Err(format!(
                "parameter 'joints' names {} joints, the arm has {n}",
                joints.len()
            ));
        }
        if let Some((_, dup)) = joints
            .iter()
            .enumerate()
            .find(|(k, j)| joints[..*k].contains(j))
        {
            return Err(format!("parameter 'joints' names '{dup}' twice"));
        }
        let (q0, qd0) = (p.initial_positions, p.initial_velocities);
        for (name, v) in [
            (names::initial_positions, &q0),
            (names::initial_velocities, &qd0),
        ] {
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "parameter '{name}' needs {n} finite values, got {v:?}"
                ));
            }
        }
        Ok(Config {
            gravity_mode,
            rate_hz: count(names::rate_hz, p.rate_hz)?,
            max_substep_s: p.max_substep,
            joints,
            arm,
            initial_positions: q0,
            initial_velocities: qd0,
            command_timeout_s: p.command_timeout,
            lockstep: p.lockstep,
            wait_for_first_command: p.wait_for_first_command,
            publish_odometry: p.publish_odometry,
            publish_end_effector: p.publish_end_effector,
            aux_every: count(names::aux_every, p.aux_every)?,
            diagnostics_period_s: p.diagnostics_period,
            max_joint_velocity: p.max_joint_velocity,
        })
    }
}

/// Accept a change only if the configuration it leads to is valid.
pub fn validator(arm_file: Arc<ArmFile>) -> Validator {
    Box::new(move |store, changes| Config::build(store, changes, &arm_file).map(|_| ()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ros_conventions::params::accept_all;

    fn read_file(path: &str) -> std::io::Result<String> {
        std::fs::read_to_string(path)
    }

    #[test]
    fn defaults_and_rejections() {
        let store = ParameterStore::new(declarations(), vec![], &accept_all()).unwrap();
        let arm_file = ArmFile::new(read_file);
        let c = Config::build(&store, &[], &arm_file).unwrap();
        assert_eq!(c.arm, ArmParams::paper());
        assert_eq!(c.gravity_mode, Mode::Ground);
        let bad = Config::build(
            &store,
            &[(names::gravity_mode.into(), V::String("moon".into()))],
            &arm_file,
        )
        .unwrap_err();
        assert!(bad.contains("moon"), "{bad}");
        let bad = Config::build(
            &store,
            &[(names::joints.into(), V::StringArray(vec!["a".into()]))],
            &arm_file,
        )
        .unwrap_err();
        assert!(bad.contains("joints"), "{bad}");
    }

    /// The arm file is read once: deleted, then edited, after start-up, it neither refuses
    /// a later `gravity_mode` switch nor changes the model; an unreadable path is an error
    /// that names it.
    #[test]
    fn the_arm_file_is_read_once_and_a_later_switch_uses_the_arm_read_then() {
        let dir = std::env::temp_dir().join(format!("plant_sim_arm_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("arm.toml");
        let text = include_str!("../config/paper_arm.toml");
        let heavier = text.replacen("mass = 3.0", "mass = 4.5", 1);
        assert_ne!(heavier, text, "the test edits the second link's mass");
        std::fs::write(&path, text).unwrap();
        let overrides = vec![(
            names::arm_file.to_string(),
            V::String(path.display().to_string()),
        )];
        let arm_file = Arc::new(ArmFile::new(read_file));
        let store =
            ParameterStore::new(declarations(), overrides, &validator(Arc::clone(&arm_file)))
                .unwrap();
        let at_start = Config::build(&store, &[], &arm_file).unwrap().arm;
        std::fs::remove_file(&path).unwrap();
        let switch = [(names::gravity_mode.to_string(), V::String("space".into()))];
        let after_delete = Config::build(&store, &switch, &arm_file).unwrap();
        assert_eq!(after_delete.arm, at_start);
        assert_eq!(after_delete.gravity_mode, Mode::Space);
        std::fs::write(&path, &heavier).unwrap();
        assert_eq!(
            Config::build(&store, &switch, &arm_file).unwrap().arm,
            at_start
        );
        let fresh = ArmFile::new(read_file);
        assert_ne!(fresh.load(&path.display().to_string()).unwrap(), at_start);
        let missing = dir.join("missing.toml").display().to_string();
        let err = fresh.load(&missing).unwrap_err();
        assert!(err.contains(&missing), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `launch_scripts/params/plant_sim.yaml` is the table's own parameter file (every
    /// parameter at its default), and the node's command line reads it back as exactly
    /// those defaults.
    #[test]
    fn the_shipped_params_file_is_the_tables_and_reads_back_as_its_defaults() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../launch_scripts/params/plant_sim.yaml"
        );
        let decls = declarations();
        ros_conventions::params::check_params_file("plant_sim", &decls, std::path::Path::new(path))
            .unwrap();
    }

    #[test]
    fn readme_shows_the_current_parameter_table() {
        let readme = include_str!("../../README.md");
        assert!(
            readme.contains(&ros_conventions::params::markdown_table(&declarations())),
            "README's parameter table is stale: paste the output of --parameters-markdown"
        );
    }
}
