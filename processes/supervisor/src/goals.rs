//! The goal driver: shows the scenario's goals to the cell one by one (the
//! servo places the goal marker), notices each being reached from the
//! controller's status, and counts the changeovers. The learning driver
//! shows the target the online learner asks for. Both are driven by the
//! supervisor's loop with the time and the latest status; neither reads a
//! clock or a port itself.

use std::time::{Duration, Instant};
use vm_msgs::{controller_state as cs, ControllerStatus};
use vm_world::Vec3;

/// A goal is sent again this often, so that a restarted servo gets it too.
pub const RESEND: Duration = Duration::from_millis(100);
/// A reached goal is held this long before the next, so that the report
/// sees the settled pose.
pub const HOLD_REACHED: Duration = Duration::from_millis(200);

/// A goal to place in the scene: its number and position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShowGoal {
    /// The goal's number (1-based, counting up).
    pub id: u64,
    /// Where the goal marker stands, world m.
    pub goal_m: Vec3,
}

/// What the driver decided this pass.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Pass {
    /// Send this goal now.
    pub show: Option<ShowGoal>,
    /// The run is over, for this reason.
    pub ended: Option<String>,
    /// A goal was reached this pass: its number and image error.
    pub reached: Option<(u64, f64)>,
}

/// The named, `random` and `idle` scenarios' goals.
pub struct GoalDriver {
    goals: Vec<Vec3>,
    next: usize,
    id: u64,
    current: Option<Vec3>,
    /// The controller has been seen working on the current goal.
    engaged: bool,
    reached_at: Option<Instant>,
    last_sent: Option<Instant>,
    /// Stop once the last goal is reached (no fixed duration).
    until_done: bool,
    last_map: u32,
    /// Goals reached.
    pub reached: u32,
    /// The current (last) goal was reached.
    pub goal_reached: bool,
    /// Map changeovers while following a route, and the largest joint jump
    /// at one, rad.
    pub changeovers: (u32, f64),
    /// Handovers after a lost camera, as the controller counts them.
    pub map_switches: u64,
}

impl GoalDriver {
    /// Shows `goals` in order; `until_done`: the run ends when the last is
    /// reached (or the controller cannot plan).
    pub fn new(goals: Vec<Vec3>, until_done: bool) -> Self {
        Self {
            goals,
            next: 0,
            id: 0,
            current: None,
            engaged: false,
            reached_at: None,
            last_sent: None,
            until_done,
            last_map: 0,
            reached: 0,
            goal_reached: false,
            changeovers: (0, 0.0),
            map_switches: 0,
        }
    }

    /// The goal being shown.
    pub fn current(&self) -> Option<Vec3> {
        self.current
    }

    /// The map of the last route followed (0: none).
    pub fn last_map(&self) -> u32 {
        self.last_map
    }

    /// One pass at `now` with the controller's latest status.
    pub fn step(&mut self, now: Instant, status: &ControllerStatus) -> Pass {
        let mut pass = Pass::default();
        if self.current.is_none() && self.next < self.goals.len() {
            self.current = Some(self.goals[self.next]);
            self.next += 1;
            self.id += 1;
            self.engaged = false;
            self.goal_reached = false;
            self.reached_at = None;
            self.last_sent = None;
        }
        let Some(goal_m) = self.current else {
            return pass;
        };
        if self
            .last_sent
            .is_none_or(|t| now.saturating_duration_since(t) > RESEND)
        {
            pass.show = Some(ShowGoal {
                id: self.id,
                goal_m,
            });
            self.last_sent = Some(now);
        }
        self.map_switches = self.map_switches.max(status.map_switches);
        let state = status.state;
        if state == cs::PLANNING || state == cs::FOLLOWING {
            self.engaged = true;
        }
        if state == cs::FOLLOWING && status.map != 0 {
            if self.last_map != 0 && status.map != self.last_map {
                self.changeovers.0 += 1;
                self.changeovers.1 = self.changeovers.1.max(status.changeover_jump_rad);
            }
            self.last_map = status.map;
        }
        if self.engaged && state == cs::REACHED && self.reached_at.is_none() {
            self.reached_at = Some(now);
            self.goal_reached = true;
            self.reached += 1;
            pass.reached = Some((self.id, status.error_px));
        }
        if let Some(t) = self.reached_at {
            if now.saturating_duration_since(t) > HOLD_REACHED {
                if self.next < self.goals.len() {
                    self.current = None; // the next goal
                    self.last_map = 0;
                } else if self.until_done {
                    pass.ended = Some("goal reached".into());
                }
            }
        }
        if state == cs::FAILED && self.until_done {
            pass.ended = Some("the controller could not plan a route".into());
        }
        pass
    }
}

/// The `learn` scenario: shows the target the learner wants.
pub struct LearnDriver {
    targets: Vec<Vec3>,
    shown: u64,
    last_sent: Option<Instant>,
}

impl LearnDriver {
    /// The learning targets, in the order the learner asks for them.
    pub fn new(targets: Vec<Vec3>) -> Self {
        Self {
            targets,
            shown: 0,
            last_sent: None,
        }
    }

    /// Targets in all.
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// One pass: the target to show (a new one, or the same one again
    /// after [`RESEND`]); an error when learning failed.
    pub fn step(&mut self, now: Instant, status: &ControllerStatus) -> anyhow::Result<Pass> {
        let mut pass = Pass::default();
        match status.state {
            cs::LEARNED => {
                pass.ended = Some("learned".into());
                return Ok(pass);
            }
            cs::FAILED => anyhow::bail!("online learning failed in the controller (see its log)"),
            _ => {}
        }
        let k = status.learn_target;
        let fresh = k != self.shown;
        let stale = self
            .last_sent
            .is_none_or(|t| now.saturating_duration_since(t) > RESEND);
        if k >= 1 && k as usize <= self.targets.len() && (fresh || stale) {
            pass.show = Some(ShowGoal {
                id: k,
                goal_m: self.targets[k as usize - 1],
            });
            self.shown = k;
            self.last_sent = Some(now);
        }
        Ok(pass)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vm_msgs::RunId;

    fn status(state: u32, map: u32) -> ControllerStatus {
        ControllerStatus {
            error_px: 0.01,
            changeover_jump_rad: 0.01,
            ..ControllerStatus::idle(RunId(1), state, map)
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn goals_are_shown_resent_reached_and_followed_by_the_next() {
        let a = Vec3::new(0.1, 0.0, 0.2);
        let b = Vec3::new(0.2, 0.0, 0.2);
        let mut d = GoalDriver::new(vec![a, b], true);
        let t0 = Instant::now();
        let p = d.step(t0, &status(cs::IDLE, 0));
        assert_eq!(p.show, Some(ShowGoal { id: 1, goal_m: a }));
        assert_eq!(d.step(t0 + 50 * MS, &status(cs::PLANNING, 0)).show, None);
        assert!(d
            .step(t0 + 101 * MS, &status(cs::FOLLOWING, 1))
            .show
            .is_some());
        // A changeover while following.
        d.step(t0 + 120 * MS, &status(cs::FOLLOWING, 2));
        assert_eq!(d.changeovers.0, 1);
        let p = d.step(t0 + 130 * MS, &status(cs::REACHED, 2));
        assert_eq!(p.reached, Some((1, 0.01)));
        // Held a moment, then the next goal.
        assert_eq!(d.step(t0 + 300 * MS, &status(cs::REACHED, 2)).ended, None);
        // The hold is over at 340 ms; the next pass shows the next goal.
        assert_eq!(d.step(t0 + 340 * MS, &status(cs::REACHED, 2)).show, None);
        let p = d.step(t0 + 342 * MS, &status(cs::REACHED, 2));
        assert_eq!(p.show, Some(ShowGoal { id: 2, goal_m: b }));
        assert_eq!(d.reached, 1);
        assert!(!d.goal_reached);
    }

    #[test]
    fn a_reached_state_before_the_controller_engaged_does_not_count() {
        // The status of the goal before (still "reached") must not end the
        // new goal at once.
        let mut d = GoalDriver::new(vec![Vec3::ZERO], true);
        let t0 = Instant::now();
        assert_eq!(d.step(t0, &status(cs::REACHED, 1)).reached, None);
        d.step(t0 + MS, &status(cs::PLANNING, 0));
        assert!(d
            .step(t0 + 2 * MS, &status(cs::REACHED, 1))
            .reached
            .is_some());
        let p = d.step(t0 + 300 * MS, &status(cs::REACHED, 1));
        assert_eq!(p.ended.as_deref(), Some("goal reached"));
    }

    #[test]
    fn a_failed_plan_ends_a_run_without_a_duration_only() {
        let mut until = GoalDriver::new(vec![Vec3::ZERO], true);
        let mut timed = GoalDriver::new(vec![Vec3::ZERO], false);
        let t0 = Instant::now();
        assert!(until.step(t0, &status(cs::FAILED, 0)).ended.is_some());
        assert!(timed.step(t0, &status(cs::FAILED, 0)).ended.is_none());
    }

    #[test]
    fn the_learner_is_shown_the_target_it_asks_for() {
        let ts = vec![Vec3::X, Vec3::Y];
        let mut d = LearnDriver::new(ts);
        let t0 = Instant::now();
        let mut s = status(cs::LEARNING, 0);
        assert_eq!(d.step(t0, &s).unwrap().show, None, "asks for none yet");
        s.learn_target = 2;
        assert_eq!(d.step(t0, &s).unwrap().show.map(|g| g.id), Some(2));
        assert_eq!(d.step(t0 + 50 * MS, &s).unwrap().show, None);
        assert!(d.step(t0 + 150 * MS, &s).unwrap().show.is_some());
        s.learn_target = 3; // beyond the list: nothing to show
        assert_eq!(d.step(t0 + 151 * MS, &s).unwrap().show, None);
        s.state = cs::LEARNED;
        assert_eq!(d.step(t0, &s).unwrap().ended.as_deref(), Some("learned"));
        s.state = cs::FAILED;
        assert!(d.step(t0, &s).is_err());
    }
}
