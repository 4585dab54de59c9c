//! The joint servo: what the "hardware" does with a command each tick.

use crate::Arm;
use vm_cell::MAX_JOINTS;

/// Why a command was refused (the servo then holds its last good one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refusal {
    /// A joint angle is NaN or infinite.
    NotFinite(usize),
    /// A joint angle lies outside its limits by more than the tolerance.
    OutOfRange(usize),
    /// The command names a different number of joints.
    WrongJointCount(usize),
    /// The message carrying the command was malformed (wrong protocol,
    /// unknown sender, NaN): refused before it reached the servo.
    Malformed,
}

/// What the servo gets in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TickInput<'a> {
    /// A command arrived in time (checked, then applied or refused).
    Command(&'a [f64]),
    /// A command arrived but was refused upstream (a malformed message).
    Refused(Refusal),
    /// No command came: a deadline miss, counted; the set point holds.
    Missed,
    /// Not running yet (the loop has not closed): the set point holds and
    /// nothing is counted.
    Idle,
}

/// What the servo did in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoTick {
    /// Joint angles after the tick, rad.
    pub joint_rad: [f64; MAX_JOINTS],
    /// Joint velocities during the tick, rad/s.
    pub velocity_radps: [f64; MAX_JOINTS],
    /// The command of this tick was refused, and why.
    pub refused: Option<Refusal>,
    /// No command arrived for this tick.
    pub missed_deadline: bool,
}

/// A position servo per joint with a velocity limit: each tick every joint
/// moves towards its set point by at most `max_velocity · dt`, and stays in
/// its limits. Commands are checked first: NaN, infinite, out-of-range
/// (beyond the limits by more than `range_tolerance_rad`) or wrongly sized
/// ones are refused and counted, and the servo holds its last good set
/// point. A tick without a command holds the set point too and counts as a
/// deadline miss. Pure: time comes in as `dt_s`.
#[derive(Clone, Debug)]
pub struct Servo {
    arm: Arm,
    max_velocity_radps: [f64; MAX_JOINTS],
    range_tolerance_rad: f64,
    joint_rad: [f64; MAX_JOINTS],
    set_point_rad: [f64; MAX_JOINTS],
    refused: u64,
    deadline_misses: u64,
}

impl Servo {
    /// A servo for `arm` starting at rest at `start_rad` (clamped into the
    /// limits): where a real arm was when it was switched on.
    pub fn new(
        arm: Arm,
        max_velocity_radps: [f64; MAX_JOINTS],
        range_tolerance_rad: f64,
        start_rad: &[f64],
    ) -> Self {
        let mut joint_rad = [0.0; MAX_JOINTS];
        let n = arm.n_joints();
        joint_rad[..n].copy_from_slice(&start_rad[..n]);
        arm.clamp_to_limits(&mut joint_rad[..n]);
        Self {
            arm,
            max_velocity_radps,
            range_tolerance_rad,
            joint_rad,
            set_point_rad: joint_rad,
            refused: 0,
            deadline_misses: 0,
        }
    }

    /// Joint angles now, rad.
    pub fn joint_rad(&self) -> &[f64] {
        &self.joint_rad[..self.arm.n_joints()]
    }

    /// Commands refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Ticks so far without a command.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Checks a command without applying it.
    pub fn check(&self, command_rad: &[f64]) -> Result<(), Refusal> {
        let n = self.arm.n_joints();
        if command_rad.len() != n {
            return Err(Refusal::WrongJointCount(command_rad.len()));
        }
        for (i, (&c, j)) in command_rad.iter().zip(&self.arm.spec().joints).enumerate() {
            if !c.is_finite() {
                return Err(Refusal::NotFinite(i));
            }
            if c < j.limits_rad[0] - self.range_tolerance_rad
                || c > j.limits_rad[1] + self.range_tolerance_rad
            {
                return Err(Refusal::OutOfRange(i));
            }
        }
        Ok(())
    }

    /// One tick of `dt_s` seconds with this tick's command, if one arrived.
    pub fn step(&mut self, command_rad: Option<&[f64]>, dt_s: f64) -> ServoTick {
        self.tick(
            match command_rad {
                Some(c) => TickInput::Command(c),
                None => TickInput::Missed,
            },
            dt_s,
        )
    }

    /// One tick of `dt_s` seconds.
    pub fn tick(&mut self, input: TickInput<'_>, dt_s: f64) -> ServoTick {
        let n = self.arm.n_joints();
        let mut refused = None;
        match input {
            TickInput::Missed => self.deadline_misses += 1,
            TickInput::Idle => {}
            TickInput::Refused(r) => {
                self.refused += 1;
                refused = Some(r);
            }
            TickInput::Command(c) => match self.check(c) {
                Ok(()) => {
                    self.set_point_rad[..n].copy_from_slice(c);
                    self.arm.clamp_to_limits(&mut self.set_point_rad[..n]);
                }
                Err(r) => {
                    self.refused += 1;
                    refused = Some(r);
                }
            },
        }
        let mut velocity = [0.0; MAX_JOINTS];
        for i in 0..n {
            let max_step = self.max_velocity_radps[i] * dt_s;
            let step = (self.set_point_rad[i] - self.joint_rad[i]).clamp(-max_step, max_step);
            self.joint_rad[i] += step;
            velocity[i] = if dt_s > 0.0 { step / dt_s } else { 0.0 };
        }
        ServoTick {
            joint_rad: self.joint_rad,
            velocity_radps: velocity,
            refused,
            missed_deadline: input == TickInput::Missed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ArmSpec, JointSpec, Vec3};

    fn servo() -> Servo {
        let joint = |lo: f64, hi: f64| JointSpec {
            axis: Vec3::Y,
            link_m: Vec3::new(0.0, 0.0, 0.3),
            link_radius_m: 0.02,
            limits_rad: [lo, hi],
        };
        let arm = Arm::new(ArmSpec {
            base_m: Vec3::ZERO,
            joints: vec![joint(-1.0, 1.0), joint(-2.0, 2.0)],
        });
        let mut vmax = [0.0; MAX_JOINTS];
        vmax[0] = 1.0;
        vmax[1] = 2.0;
        Servo::new(arm, vmax, 0.01, &[0.0, 0.0])
    }

    #[test]
    fn joints_move_at_most_at_their_velocity_limit() {
        let mut s = servo();
        let t = s.step(Some(&[0.5, 0.5]), 0.001);
        assert!((t.joint_rad[0] - 0.001).abs() < 1e-15);
        assert!((t.joint_rad[1] - 0.002).abs() < 1e-15);
        assert!((t.velocity_radps[1] - 2.0).abs() < 1e-9);
        for _ in 0..2000 {
            s.step(Some(&[0.5, 0.5]), 0.001);
        }
        assert!((s.joint_rad()[0] - 0.5).abs() < 1e-12 && (s.joint_rad()[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn nan_and_out_of_range_commands_are_refused_counted_and_held() {
        let mut s = servo();
        s.step(Some(&[0.2, 0.0]), 1.0);
        let t = s.step(Some(&[f64::NAN, 0.0]), 1.0);
        assert_eq!(t.refused, Some(Refusal::NotFinite(0)));
        let t = s.step(Some(&[0.0, 2.5]), 1.0);
        assert_eq!(t.refused, Some(Refusal::OutOfRange(1)));
        let t = s.step(Some(&[0.0]), 1.0);
        assert_eq!(t.refused, Some(Refusal::WrongJointCount(1)));
        assert_eq!(s.refused(), 3);
        assert!(
            (s.joint_rad()[0] - 0.2).abs() < 1e-12,
            "held the last good set point"
        );
        // Within the tolerance past a limit: accepted, clamped.
        assert_eq!(s.step(Some(&[1.005, 0.0]), 10.0).refused, None);
        assert_eq!(s.joint_rad()[0], 1.0);
    }

    #[test]
    fn a_tick_without_a_command_holds_and_counts_a_miss() {
        let mut s = servo();
        s.step(Some(&[0.3, 0.0]), 0.1);
        let before = s.joint_rad()[0];
        let t = s.step(None, 0.1);
        assert!(t.missed_deadline);
        assert_eq!(s.deadline_misses(), 1);
        assert!(
            s.joint_rad()[0] > before,
            "keeps moving towards the held set point"
        );
    }

    #[test]
    fn restart_comes_back_at_the_given_pose() {
        let s = servo();
        let arm = s.arm.clone();
        let again = Servo::new(arm, s.max_velocity_radps, 0.01, &[0.7, -0.3]);
        assert_eq!(again.joint_rad(), &[0.7, -0.3]);
    }
}
