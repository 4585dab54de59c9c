//! The servo simulator's tick, without IPC: apply this tick's command (or
//! hold), integrate the joints, compute the ground truth the cell reports
//! (clearance per link, exact for the nearest and bounded for the rest;
//! collision) and fill in the `JointState`.

use vm_cell::MAX_JOINTS;
use vm_config::GroupConfig;
use vm_msgs::{Header, JointCommand, JointState, Sender};
use vm_world::{Arm, Camera, Refusal, Scene, Servo, SimCell, TickInput, WorldSpec};

/// The simulated hardware.
pub struct Hardware {
    servo: Servo,
    cell: SimCell,
    n: usize,
    dt_s: f64,
    goal_m: [f64; 3],
    goal_id: u64,
    clamp: bool,
}

/// The start pose from a comma-separated list of radians.
pub fn parse_pose(text: &str, n_joints: usize) -> Result<[f64; MAX_JOINTS], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>().map_err(|e| format!("{t:?}: {e}")))
        .collect::<Result<_, _>>()?;
    if v.len() != n_joints || v.iter().any(|x| !x.is_finite()) {
        return Err(format!("need {n_joints} finite angles, got {text:?}"));
    }
    let mut out = [0.0; MAX_JOINTS];
    out[..n_joints].copy_from_slice(&v);
    Ok(out)
}

impl Hardware {
    /// The cell of `world` with the servo settings of `group`, the arm at
    /// rest at `start_rad`.
    pub fn new(world: &WorldSpec, group: &GroupConfig, start_rad: &[f64]) -> Self {
        let arm = Arm::new(world.arm.clone());
        let n = arm.n_joints();
        let mut vmax = [0.0; MAX_JOINTS];
        vmax[..n].fill(group.servo_max_velocity_radps);
        let servo = Servo::new(
            arm.clone(),
            vmax,
            group.servo_range_tolerance_rad,
            start_rad,
        );
        let cell = SimCell::new(
            arm,
            world.cameras.clone().map(Camera::new),
            Scene::new(world.obstacles.clone()),
        );
        // The thread that makes the hardware ticks it: grow its contact
        // workspace now, not in the first cycle with a link in an obstacle.
        cell.scene().warm_up();
        Self {
            servo,
            cell,
            n,
            dt_s: group.period_us as f64 * 1e-6,
            goal_m: [f64::NAN; 3],
            goal_id: 0,
            clamp: false,
        }
    }

    /// Joint angles now.
    pub fn joint_rad(&self) -> &[f64] {
        self.servo.joint_rad()
    }

    /// Clamp out-of-range commands to the limits instead of refusing them.
    pub fn set_clamp(&mut self, clamp: bool) {
        self.clamp = clamp;
    }

    /// The goal marker and its number.
    pub fn goal(&self) -> ([f64; 3], u64) {
        (self.goal_m, self.goal_id)
    }

    /// Places the goal marker.
    pub fn set_goal(&mut self, goal_m: [f64; 3], goal_id: u64) {
        self.goal_m = goal_m;
        self.goal_id = goal_id;
    }

    /// One tick: `command` is this tick's command if it came (`None`: a
    /// deadline miss, or the loop has not started yet and `count_miss` is
    /// false). Returns the new state; its header is the caller's to stamp.
    pub fn tick(
        &mut self,
        command: Option<&JointCommand>,
        count_miss: bool,
        seq: u64,
    ) -> JointState {
        let clamped;
        let input = match command {
            Some(c) => match c.validate(self.n) {
                // A malformed message never reaches the servo as angles.
                Err(vm_msgs::Invalid::Count("n_joints", k)) => {
                    TickInput::Refused(Refusal::WrongJointCount(k as usize))
                }
                Err(_) => TickInput::Refused(Refusal::Malformed),
                Ok(()) if self.clamp => {
                    clamped = self.cell.arm().clamped(&c.joint_rad[..self.n]);
                    TickInput::Command(&clamped[..self.n])
                }
                Ok(()) => TickInput::Command(&c.joint_rad[..self.n]),
            },
            None if count_miss => TickInput::Missed,
            // Before the loop closes: hold, count nothing.
            None => TickInput::Idle,
        };
        let tick = self.servo.tick(input, self.dt_s);
        let mut clearance = [f64::INFINITY; MAX_JOINTS];
        self.cell
            .link_clearances_bounded(&tick.joint_rad[..self.n], &mut clearance);
        let collision = clearance[..self.n].iter().any(|&c| c <= 0.0);
        JointState {
            header: Header::new(vm_msgs::RunId::STANDALONE, Sender::Servo, seq, 0),
            joint_rad: tick.joint_rad,
            joint_velocity_radps: tick.velocity_radps,
            clearance_m: clearance,
            goal_m: self.goal_m,
            n_joints: self.n as u32,
            collision: collision as u32,
            rejected_commands: self.servo.refused(),
            deadline_misses: self.servo.deadline_misses(),
            goal_id: self.goal_id,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hardware(start_rad: &[f64]) -> Hardware {
        let doc = vm_config::Document::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/default.toml"
        ))
        .unwrap();
        let world = WorldSpec::from_document(&doc).unwrap();
        Hardware::new(&world, &doc.group().unwrap(), start_rad)
    }

    fn command(theta: &[f64]) -> JointCommand {
        let mut c = JointCommand::zeroed(vm_msgs::RunId::STANDALONE);
        c.n_joints = theta.len() as u32;
        c.joint_rad[..theta.len()].copy_from_slice(theta);
        c
    }

    #[test]
    fn nan_and_out_of_range_commands_are_refused_counted_and_held() {
        let mut hw = hardware(&[0.1, 0.8, 1.2, 0.5]);
        let held = hw
            .tick(Some(&command(&[0.1, 0.8, 1.2, 0.5])), true, 1)
            .joint_rad;
        let s = hw.tick(Some(&command(&[0.1, f64::NAN, 1.2, 0.5])), true, 2);
        assert_eq!(s.rejected_commands, 1);
        assert_eq!(s.joint_rad, held, "held after a NaN command");
        let s = hw.tick(Some(&command(&[0.1, 0.8, 9.0, 0.5])), true, 3);
        assert_eq!(s.rejected_commands, 2, "9 rad is beyond the elbow's limits");
        assert_eq!(s.joint_rad, held);
        let s = hw.tick(Some(&command(&[0.1, 0.8, 1.2])), true, 4);
        assert_eq!(s.rejected_commands, 3, "three joints for a four-joint arm");
        // Clamping (online learning) takes the out-of-range one to the limit.
        hw.set_clamp(true);
        let s = hw.tick(Some(&command(&[0.1, 0.8, 9.0, 0.5])), true, 5);
        assert_eq!(s.rejected_commands, 3);
        assert!(s.joint_rad[2] > held[2], "moves towards the limit");
        let s = hw.tick(Some(&command(&[0.1, 0.8, f64::NAN, 0.5])), true, 6);
        assert_eq!(s.rejected_commands, 4, "NaN is refused even when clamping");
    }

    #[test]
    fn a_missing_command_is_a_deadline_miss_once_the_loop_runs() {
        let mut hw = hardware(&[0.0; 4]);
        assert_eq!(
            hw.tick(None, false, 1).deadline_misses,
            0,
            "not before the loop closes"
        );
        assert_eq!(hw.tick(None, true, 2).deadline_misses, 1);
    }

    #[test]
    fn start_poses_parse_or_say_why() {
        assert_eq!(
            parse_pose("0.1, -0.2,0.3,0", 4).unwrap()[..4],
            [0.1, -0.2, 0.3, 0.0]
        );
        assert!(parse_pose("0.1,0.2", 4).is_err());
        assert!(parse_pose("0.1,nan,0,0", 4).is_err());
        assert!(parse_pose("a,b,c,d", 4).is_err());
    }
}

/// The process's cycle: its ports, its step and its wake-up, driven by
/// `vm_node::run` in the binary (and by the tests without a process).
pub mod stage;
