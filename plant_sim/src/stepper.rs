//! The plant's side of the control period, in one place: the torque held between commands
//! (a zero-order hold), the command timeout that falls back to zero torque, integration to a
//! requested time in RK4 sub-steps no longer than `max_substep`, and what happens when an
//! integration fails or the arm runs away (stop the arm and go on, or report and stop). The
//! plant node's loops (real time and lockstep) and the offline runner
//! (`closed_loop::runner`) all step the arm through [`Stepper`].
//!
//! Pure: times are plant times \[s\] passed in, no clock, no I/O; no allocation per step
//! (a divergence stop copies the state once).

use thiserror::Error;

use crate::{BASE_DOF, Plant, PlantError};

/// What a diverged step leaves behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnDivergence {
    /// Stop the arm where it is (rates zero, joint angles wrapped to `[-pi, pi)`, time
    /// advanced to the end of the step) so that a live loop recovers instead of running away
    /// for good (the node).
    StopArm,
    /// Leave the plant as the failed step left it and report: the caller ends the run (the
    /// offline runner).
    Report,
}

/// The stepper's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepperParams {
    /// Longest RK4 sub-step of [`Stepper::advance_by`] \[s\] (> 0; the node's 0.25 ms).
    pub max_substep_s: f64,
    /// Zero torque once no command came for this long \[s\] of plant time (> 0; infinite:
    /// never; the node's 0.1 s).
    pub command_timeout_s: f64,
    /// A joint rate above this is a runaway [rad/s] (> 0; infinite: none; the node's 50).
    pub max_joint_velocity: f64,
    pub on_divergence: OnDivergence,
}

/// Why a step diverged.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Divergence {
    /// The integration failed (a non-finite state or torque, a singular mass matrix).
    #[error(transparent)]
    Integration(#[from] PlantError),
    /// A joint rate beyond `max_joint_velocity`.
    #[error("joint rate above {limit} rad/s (joint {joint}: {rate} rad/s)")]
    Runaway { joint: usize, rate: f64, limit: f64 },
}

/// Counted since the stepper was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepperCounts {
    /// Commands timed out (each a switch to zero torque).
    pub timeouts: u64,
    /// Integrations that failed.
    pub integration_failures: u64,
    /// Arm stops after a divergence ([`OnDivergence::StopArm`]).
    pub divergence_stops: u64,
}

/// The arm with its held torque (see the module doc).
#[derive(Debug, Clone)]
pub struct Stepper {
    plant: Plant,
    params: StepperParams,
    tau: Vec<f64>,
    /// Plant time of the last command.
    last_command: Option<f64>,
    holding_zero: bool,
    counts: StepperCounts,
}

impl Stepper {
    /// Holds zero torque until the first command.
    pub fn new(plant: Plant, params: StepperParams) -> Self {
        assert!(
            params.max_substep_s > 0.0
                && params.command_timeout_s > 0.0
                && params.max_joint_velocity > 0.0,
            "stepper parameters must be > 0: {params:?}"
        );
        let n = plant.n();
        Stepper {
            plant,
            params,
            tau: vec![0.0; n],
            last_command: None,
            holding_zero: true,
            counts: StepperCounts::default(),
        }
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, to switch its mode or to read what needs `&mut` (e.g. `true_u_w`).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    pub fn params(&self) -> &StepperParams {
        &self.params
    }

    pub fn set_params(&mut self, params: StepperParams) {
        self.params = params;
    }

    /// The torque held now [N m].
    pub fn tau(&self) -> &[f64] {
        &self.tau
    }

    /// Zero torque is held (no command yet, or the last one timed out).
    pub fn holding_zero(&self) -> bool {
        self.holding_zero
    }

    pub fn counts(&self) -> &StepperCounts {
        &self.counts
    }

    /// A command at plant time `t` \[s\]: the arm moves to `t` under the torque held so far,
    /// then holds `tau` [N m] (`n` values).
    pub fn command(&mut self, t: f64, tau: &[f64]) -> Result<(), Divergence> {
        let moved = self.advance_to(t);
        self.hold(t, tau);
        moved
    }

    /// Hold `tau` [N m] from plant time `t` \[s\] on, without moving the arm (lockstep and
    /// the runner: the command is for the period that starts now).
    pub fn hold(&mut self, t: f64, tau: &[f64]) {
        self.tau.copy_from_slice(tau);
        self.last_command = Some(t);
        self.holding_zero = false;
    }

    /// At plant time `t` \[s\]: if the last command is older than `command_timeout`, the arm
    /// moves to `t` under it and zero torque is held from then on. Returns whether that
    /// happened now (once per timeout).
    pub fn check_timeout(&mut self, t: f64) -> Result<bool, Divergence> {
        match self.last_command {
            Some(c) if !self.holding_zero && t - c > self.params.command_timeout_s => {
                let moved = self.advance_to(t);
                self.tau.fill(0.0);
                self.holding_zero = true;
                self.counts.timeouts += 1;
                moved.map(|()| true)
            }
            _ => Ok(false),
        }
    }

    /// Integrate from the plant's time to `t` \[s\] under the held torque (nothing if `t` is
    /// not later).
    pub fn advance_to(&mut self, t: f64) -> Result<(), Divergence> {
        let h = t - self.plant.t();
        if h <= 0.0 {
            return Ok(());
        }
        self.advance_by(h)
    }

    /// Integrate `h` \[s\] under the held torque in sub-steps no longer than `max_substep`.
    pub fn advance_by(&mut self, h: f64) -> Result<(), Divergence> {
        let substeps = (h / self.params.max_substep_s).ceil().max(1.0) as u32;
        self.step(h, substeps)
    }

    /// Integrate `h` \[s\] under the held torque in exactly `substeps` RK4 sub-steps; on a
    /// divergence, what [`StepperParams::on_divergence`] says.
    pub fn step(&mut self, h: f64, substeps: u32) -> Result<(), Divergence> {
        let t = self.plant.t();
        let result = match self.plant.step(&self.tau, h, substeps) {
            Ok(()) => self.runaway(),
            Err(e) => {
                self.counts.integration_failures += 1;
                Err(Divergence::Integration(e))
            }
        };
        if result.is_err() && self.params.on_divergence == OnDivergence::StopArm {
            let mut st = self.plant.state().clone();
            for v in st.vs.iter_mut() {
                *v = 0.0;
            }
            for q in st.qs.as_mut_slice()[BASE_DOF..].iter_mut() {
                *q = (*q + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
            }
            st.t = t + h;
            if self.plant.set_state(st).is_ok() {
                self.counts.divergence_stops += 1;
            }
        }
        result
    }

    fn runaway(&self) -> Result<(), Divergence> {
        let limit = self.params.max_joint_velocity;
        match self
            .plant
            .qd()
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs() > limit)
        {
            Some((joint, &rate)) => Err(Divergence::Runaway { joint, rate, limit }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    //! One test per rule of the stepper, named for what it asserts.

    use super::*;
    use crate::{ArmParams, Mode, PAPER_CIRCLE_START_Q, PAPER_CIRCLE_START_QD};

    fn plant() -> Plant {
        let mut p = Plant::new(ArmParams::paper(), Mode::Ground).unwrap();
        p.reset(&PAPER_CIRCLE_START_Q, &PAPER_CIRCLE_START_QD)
            .unwrap();
        p
    }

    fn params(on_divergence: OnDivergence) -> StepperParams {
        StepperParams {
            max_substep_s: 0.25e-3,
            command_timeout_s: 0.1,
            max_joint_velocity: 50.0,
            on_divergence,
        }
    }

    fn stepper() -> Stepper {
        Stepper::new(plant(), params(OnDivergence::StopArm))
    }

    #[test]
    fn zero_torque_is_held_until_the_first_command() {
        let mut s = stepper();
        assert!(s.holding_zero());
        assert_eq!(s.tau(), [0.0, 0.0]);
        s.advance_to(0.01).unwrap();
        let mut p = plant();
        p.step(&[0.0, 0.0], 0.01, 40).unwrap();
        assert_eq!(
            s.plant().state(),
            p.state(),
            "fell under gravity with zero torque"
        );
        assert_eq!(
            s.check_timeout(10.0),
            Ok(false),
            "no command, nothing times out"
        );
    }

    #[test]
    fn a_command_moves_the_arm_to_its_time_under_the_held_torque_then_holds_the_new_one() {
        let mut s = stepper();
        s.command(0.0, &[10.0, 2.0]).unwrap();
        s.command(0.003, &[-5.0, 1.0]).unwrap();
        assert_eq!(s.tau(), [-5.0, 1.0]);
        assert!(!s.holding_zero());
        let mut p = plant();
        p.step(&[10.0, 2.0], 0.003, 12).unwrap();
        assert_eq!(s.plant().state(), p.state());
    }

    #[test]
    fn advance_takes_sub_steps_no_longer_than_max_substep() {
        let mut s = stepper();
        s.hold(0.0, &[3.0, 1.0]);
        s.advance_by(1e-3).unwrap();
        // 0.0011 s: ceil(4.4) = 5 sub-steps.
        s.advance_by(1.1e-3).unwrap();
        let mut p = plant();
        p.step(&[3.0, 1.0], 1e-3, 4).unwrap();
        p.step(&[3.0, 1.0], 1.1e-3, 5).unwrap();
        assert_eq!(s.plant().state(), p.state());
    }

    #[test]
    fn advancing_to_a_time_not_later_than_the_plants_does_nothing() {
        let mut s = stepper();
        s.advance_to(0.002).unwrap();
        let before = s.plant().state().clone();
        s.advance_to(0.002).unwrap();
        s.advance_to(0.001).unwrap();
        assert_eq!(s.plant().state(), &before);
    }

    #[test]
    fn step_is_the_plants_step_under_the_held_torque() {
        // The offline runner's path: bit for bit what it computed before the stepper.
        let mut s = Stepper::new(plant(), params(OnDivergence::Report));
        let mut p = plant();
        for k in 0..100 {
            let tau = [20.0 * (k as f64 * 0.1).sin(), 3.0];
            s.hold(k as f64 * 1e-3, &tau);
            s.step(1e-3, 1).unwrap();
            p.step(&tau, 1e-3, 1).unwrap();
        }
        assert_eq!(s.plant().state(), p.state());
    }

    #[test]
    fn a_command_older_than_the_timeout_switches_to_zero_torque_once() {
        let mut s = stepper();
        s.command(0.0, &[10.0, 2.0]).unwrap();
        assert_eq!(
            s.check_timeout(0.1),
            Ok(false),
            "exactly the timeout: not yet"
        );
        assert_eq!(s.check_timeout(0.1001), Ok(true));
        assert!(s.holding_zero());
        assert_eq!(s.tau(), [0.0, 0.0]);
        assert_eq!(
            s.plant().t(),
            0.1001,
            "moved to the timeout under the old torque"
        );
        assert_eq!(s.check_timeout(0.5), Ok(false), "once per timeout");
        assert_eq!(s.counts().timeouts, 1);
        s.command(0.6, &[1.0, 1.0]).unwrap();
        assert_eq!(s.check_timeout(0.65), Ok(false));
        assert_eq!(s.check_timeout(0.71), Ok(true));
        assert_eq!(s.counts().timeouts, 2);
    }

    #[test]
    fn a_runaway_stops_the_arm_and_the_loop_goes_on() {
        let mut s = stepper();
        s.hold(0.0, &[5000.0, -5000.0]);
        let e = s.advance_by(0.05).unwrap_err();
        assert!(matches!(e, Divergence::Runaway { limit: 50.0, .. }), "{e}");
        assert!(s.plant().qd().iter().all(|&v| v == 0.0), "rates zeroed");
        assert!(
            s.plant()
                .q()
                .iter()
                .all(|q| (-std::f64::consts::PI..std::f64::consts::PI).contains(q)),
            "angles wrapped: {:?}",
            s.plant().q()
        );
        assert!((s.plant().t() - 0.05).abs() < 1e-15);
        assert_eq!(s.counts().divergence_stops, 1);
        assert_eq!(s.counts().integration_failures, 0);
        s.hold(0.05, &[0.0, 0.0]);
        s.advance_by(0.01).unwrap();
    }

    #[test]
    fn a_failed_integration_is_counted_and_stops_the_arm_or_is_reported() {
        let mut s = stepper();
        s.hold(0.0, &[f64::NAN, 0.0]);
        let e = s.advance_by(1e-3).unwrap_err();
        assert!(matches!(e, Divergence::Integration(_)), "{e}");
        assert_eq!(s.counts().integration_failures, 1);
        assert_eq!(s.counts().divergence_stops, 1);
        assert!(
            (s.plant().t() - 1e-3).abs() < 1e-15,
            "stopped at the end of the step"
        );

        let mut r = Stepper::new(plant(), params(OnDivergence::Report));
        r.hold(0.0, &[f64::NAN, 0.0]);
        let e = r.step(1e-3, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            plant()
                .step(&[f64::NAN, 0.0], 1e-3, 1)
                .unwrap_err()
                .to_string()
        );
        assert_eq!(
            r.plant().state(),
            plant().state(),
            "left as the failed step left it"
        );
        assert_eq!(r.counts().divergence_stops, 0);
    }
}
