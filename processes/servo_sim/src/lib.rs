//! The servo simulator's tick, without IPC: apply this tick's command (or
//! hold), integrate the joints, compute the ground truth the cell reports
//! (clearance per link, collision) and fill in the `JointState`.

use vm_cell::MAX_JOINTS;
use vm_config::Config;
use vm_msgs::{Header, JointCommand, JointState, Sender};
use vm_world::{Arm, Camera, Scene, Servo, SimCell};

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
    /// The cell of `cfg`, the arm at rest at `start_rad`.
    pub fn new(cfg: &Config, start_rad: &[f64]) -> Self {
        let arm = Arm::new(cfg.arm.clone());
        let n = arm.n_joints();
        let mut vmax = [0.0; MAX_JOINTS];
        vmax[..n].fill(cfg.group.servo_max_velocity_radps);
        let servo = Servo::new(
            arm.clone(),
            vmax,
            cfg.group.servo_range_tolerance_rad,
            start_rad,
        );
        let cell = SimCell::new(
            arm,
            cfg.cameras.clone().map(Camera::new),
            Scene::new(cfg.obstacles.clone()),
        );
        Self {
            servo,
            cell,
            n,
            dt_s: cfg.group.period_us as f64 * 1e-6,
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
        let tick = match command {
            Some(c) => {
                if c.validate(self.n).is_err() {
                    // Counted as refused; NaN never reaches the servo.
                    let bad = [f64::NAN; MAX_JOINTS];
                    self.servo.step(Some(&bad[..self.n]), self.dt_s)
                } else if self.clamp {
                    let t = self.cell.arm().clamped(&c.joint_rad[..self.n]);
                    self.servo.step(Some(&t[..self.n]), self.dt_s)
                } else {
                    self.servo.step(Some(&c.joint_rad[..self.n]), self.dt_s)
                }
            }
            None if count_miss => self.servo.step(None, self.dt_s),
            None => {
                // Before the loop closes: hold without counting a miss.
                let hold: [f64; MAX_JOINTS] = {
                    let mut h = [0.0; MAX_JOINTS];
                    h[..self.n].copy_from_slice(self.servo.joint_rad());
                    h
                };
                let misses = self.servo.deadline_misses();
                let t = self.servo.step(Some(&hold[..self.n]), self.dt_s);
                debug_assert_eq!(misses, self.servo.deadline_misses());
                t
            }
        };
        let mut clearance = [f64::INFINITY; MAX_JOINTS];
        self.cell
            .link_clearances(&tick.joint_rad[..self.n], &mut clearance);
        let collision = clearance[..self.n].iter().any(|&c| c <= 0.0);
        JointState {
            header: Header::new(Sender::Servo, seq, 0),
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
