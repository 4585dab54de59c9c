//! The goal driver: shows the scenario's goals to the cell one by one (the
//! servo places the goal marker), notices each being reached from the
//! controller's status, and counts the changeovers. The learning driver
//! shows the target the online learner asks for. Both are driven by the
//! supervisor's loop with the time and the latest status; neither reads a
//! clock or a port itself.

use serde::Serialize;
use std::time::{Duration, Instant};
use vm_msgs::{controller_state as cs, hold_reason as hr, ControllerStatus};
use vm_world::Vec3;

/// A goal is sent again this often, so that a restarted servo gets it too.
pub const RESEND: Duration = Duration::from_millis(100);
/// A reached goal is held this long before the next, so that the report
/// sees the settled pose.
pub const HOLD_REACHED: Duration = Duration::from_millis(200);
/// A goal the controller holds on for a reason that does not pass (no map
/// sees it, no route, …) this long is given up as unreachable. Well above
/// the settle time and one planning job; with them, well inside the 1 s in
/// which an unreachable goal is to be reported.
pub const UNREACHABLE_AFTER: Duration = Duration::from_millis(400);
/// A hold this long goes into the goal's record.
pub const NOTE_HOLD: Duration = Duration::from_millis(100);
/// Holds kept per goal.
const MAX_HOLDS: usize = 8;
/// Maps kept per goal.
const MAX_MAPS: usize = 8;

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
    /// A goal was given up this pass: its record.
    pub given_up: Option<GoalRecord>,
}

/// How a goal ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalOutcome {
    /// The controller reported it reached.
    Reached,
    /// The controller held for a reason that does not pass
    /// ([`UNREACHABLE_AFTER`]).
    Unreachable,
    /// Not reached within the goal timeout.
    TimedOut,
    /// The run ended while the goal was being worked on.
    InProgress,
}

/// A hold of the controller while a goal was shown.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HoldSpan {
    /// The controller's state (`idle`, `planning`, `holding`, `failed`).
    pub state: &'static str,
    /// Why ([`vm_msgs::hold_reason::name`]).
    pub reason: &'static str,
    /// When it began, s after the goal was shown.
    pub from_s: f64,
    /// How long it lasted, s.
    pub for_s: f64,
}

/// One goal of the run and what became of it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GoalRecord {
    /// The goal's number.
    pub id: u64,
    /// Where it stood, world m.
    pub goal_m: [f64; 3],
    /// How it ended.
    pub outcome: GoalOutcome,
    /// Why it was not reached (the controller's hold reason).
    pub reason: Option<&'static str>,
    /// When it was shown, s after the run began.
    pub shown_at_s: f64,
    /// From shown to reached (or given up), s.
    pub for_s: f64,
    /// The maps that followed its route, in order.
    pub maps: Vec<u32>,
    /// The image error at the end, as the controller measures it in the
    /// active map's cameras, px (`null`: unknown).
    pub error_px: Option<f64>,
    /// Holds of [`NOTE_HOLD`] or longer (the first few).
    pub holds: Vec<HoldSpan>,
    /// Servo ticks with a link in an obstacle while it was shown (ground
    /// truth, for the report only).
    pub collisions: u64,
    /// Ground truth, for the report only: with the arm out of the way, both
    /// cameras of some map see the goal's marker whole (`null`: not
    /// judged). A goal no map can see whole (an obstacle cuts its marker in
    /// both front cameras) is unreachable by construction.
    pub a_map_sees_it: Option<bool>,
}

impl GoalRecord {
    /// "reached", "unreachable", "timed out", "in progress".
    pub fn outcome_phrase(&self) -> &'static str {
        match self.outcome {
            GoalOutcome::Reached => "reached",
            GoalOutcome::Unreachable => "unreachable",
            GoalOutcome::TimedOut => "timed out",
            GoalOutcome::InProgress => "in progress",
        }
    }
}

/// Whether a hold reason passes by itself (a stale camera comes back, a
/// new goal settles) or stays until the goal changes.
fn lasting(hold: u32) -> bool {
    matches!(
        hold,
        hr::NO_GOAL
            | hr::GOAL_UNSEEN
            | hr::END_EFFECTOR_UNSEEN
            | hr::NO_ROUTE
            | hr::PLAN_FAILED
            | hr::ARM_NOT_FOLLOWING
    )
}

fn state_name(state: u32) -> &'static str {
    match state {
        cs::IDLE => "idle",
        cs::PLANNING => "planning",
        cs::FOLLOWING => "following",
        cs::REACHED => "reached",
        cs::HOLDING => "holding",
        cs::FAILED => "failed",
        cs::LEARNING => "learning",
        cs::LEARNED => "learned",
        _ => "unknown",
    }
}

/// The goal being worked on.
struct Current {
    record: GoalRecord,
    shown: Instant,
    /// The controller has been seen working on this goal.
    engaged: bool,
    reached_at: Option<Instant>,
    last_sent: Option<Instant>,
    /// Since when the controller has held for a lasting reason.
    lasting_since: Option<Instant>,
    /// The hold going on: (state, reason, since).
    hold: Option<(u32, u32, Instant)>,
    last_status: (u32, u32),
    /// The run's collision count when it was shown.
    collisions_before: u64,
}

/// The named, `random` and `idle` scenarios' goals.
pub struct GoalDriver {
    goals: Vec<Vec3>,
    next: usize,
    id: u64,
    current: Option<Current>,
    /// The last goal shown (kept when its record is closed).
    last_goal: Option<Vec3>,
    /// Stop once the last goal is done (no fixed duration).
    until_done: bool,
    /// A goal not reached in this time is given up.
    timeout: Duration,
    t0: Option<Instant>,
    last_map: u32,
    /// Every goal shown, in order, once done.
    pub records: Vec<GoalRecord>,
    /// Goals reached.
    pub reached: u32,
    /// The current (last) goal was reached.
    pub goal_reached: bool,
    /// Map changeovers while following a route, and the largest joint jump
    /// at one, rad.
    pub changeovers: (u32, f64),
    /// Handovers after a lost camera, as the controller counts them.
    pub map_switches: u64,
    /// Holds over 1 s with no reason given, over the run.
    pub unexplained_holds: u32,
    /// The run's collision ticks so far (set by the caller each pass).
    pub collisions: u64,
    /// Per goal, [`GoalRecord::a_map_sees_it`].
    seen: Vec<bool>,
}

impl GoalDriver {
    /// Shows `goals` in order; `until_done`: the run ends when the last is
    /// done (reached or given up); a goal not reached in `timeout` is
    /// given up.
    pub fn new(goals: Vec<Vec3>, until_done: bool, timeout: Duration) -> Self {
        Self {
            goals,
            next: 0,
            id: 0,
            current: None,
            last_goal: None,
            until_done,
            timeout,
            t0: None,
            last_map: 0,
            records: Vec::new(),
            reached: 0,
            goal_reached: false,
            changeovers: (0, 0.0),
            map_switches: 0,
            unexplained_holds: 0,
            collisions: 0,
            seen: Vec::new(),
        }
    }

    /// Notes, per goal in order, whether a map can see it whole with the
    /// arm out of the way (ground truth; the report only).
    pub fn with_visibility(mut self, seen: Vec<bool>) -> Self {
        self.seen = seen;
        self
    }

    /// Goals done that a map can see whole, and of those, reached.
    pub fn seen_by_a_map(&self) -> (usize, usize) {
        let done = self
            .records
            .iter()
            .filter(|r| r.outcome != GoalOutcome::InProgress && r.a_map_sees_it == Some(true));
        let (mut n, mut ok) = (0, 0);
        for r in done {
            n += 1;
            ok += usize::from(r.outcome == GoalOutcome::Reached);
        }
        (n, ok)
    }

    /// The goal being shown (or the last one).
    pub fn current(&self) -> Option<Vec3> {
        self.last_goal
    }

    /// The map of the last route followed (0: none).
    pub fn last_map(&self) -> u32 {
        self.last_map
    }

    /// Goals done (reached or given up).
    pub fn attempted(&self) -> usize {
        self.records
            .iter()
            .filter(|r| r.outcome != GoalOutcome::InProgress)
            .count()
    }

    /// Closes goal `c`'s record with `outcome` at `now`; its time counts
    /// to `end`.
    fn close(
        &mut self,
        mut c: Current,
        now: Instant,
        end: Instant,
        outcome: GoalOutcome,
        reason: Option<&'static str>,
    ) {
        self.end_hold(&mut c, now);
        c.record.collisions = self.collisions - c.collisions_before;
        c.record.outcome = outcome;
        c.record.reason = reason;
        c.record.for_s = end.saturating_duration_since(c.shown).as_secs_f64();
        self.records.push(c.record);
    }

    /// Ends the hold going on, noting it if it was long enough.
    fn end_hold(&mut self, c: &mut Current, now: Instant) {
        let Some((state, hold, since)) = c.hold.take() else {
            return;
        };
        let d = now.saturating_duration_since(since);
        if d >= Duration::from_secs(1) && hold == hr::NONE && state != cs::PLANNING {
            self.unexplained_holds += 1;
        }
        if d >= NOTE_HOLD && c.record.holds.len() < MAX_HOLDS {
            c.record.holds.push(HoldSpan {
                state: state_name(state),
                reason: hr::name(hold),
                from_s: since.saturating_duration_since(c.shown).as_secs_f64(),
                for_s: d.as_secs_f64(),
            });
        }
    }

    /// One pass at `now` with the controller's latest status.
    pub fn step(&mut self, now: Instant, status: &ControllerStatus) -> Pass {
        let mut pass = Pass::default();
        let t0 = *self.t0.get_or_insert(now);
        if self.current.is_none() && self.next < self.goals.len() {
            let goal_m = self.goals[self.next];
            self.next += 1;
            self.id += 1;
            self.goal_reached = false;
            self.last_goal = Some(goal_m);
            self.current = Some(Current {
                record: GoalRecord {
                    id: self.id,
                    goal_m: [goal_m.x, goal_m.y, goal_m.z],
                    outcome: GoalOutcome::InProgress,
                    reason: None,
                    shown_at_s: now.saturating_duration_since(t0).as_secs_f64(),
                    for_s: 0.0,
                    maps: Vec::new(),
                    error_px: None,
                    holds: Vec::new(),
                    collisions: 0,
                    a_map_sees_it: self.seen.get(self.next - 1).copied(),
                },
                shown: now,
                engaged: false,
                reached_at: None,
                last_sent: None,
                lasting_since: None,
                hold: None,
                last_status: (u32::MAX, u32::MAX),
                collisions_before: self.collisions,
            });
        }
        let Some(mut c) = self.current.take() else {
            return pass;
        };
        if c.last_sent
            .is_none_or(|t| now.saturating_duration_since(t) > RESEND)
        {
            pass.show = Some(ShowGoal {
                id: c.record.id,
                goal_m: self.last_goal.expect("a goal is shown"),
            });
            c.last_sent = Some(now);
        }
        self.map_switches = self.map_switches.max(status.map_switches);
        let (state, hold) = (status.state, status.hold);
        let error = status.error_px.is_finite().then_some(status.error_px);
        if state == cs::PLANNING || state == cs::FOLLOWING {
            c.engaged = true;
        }
        if state == cs::FOLLOWING && status.map != 0 {
            if self.last_map != 0 && status.map != self.last_map {
                self.changeovers.0 += 1;
                self.changeovers.1 = self.changeovers.1.max(status.changeover_jump_rad);
            }
            self.last_map = status.map;
            let maps = &mut c.record.maps;
            if maps.last() != Some(&status.map) && maps.len() < MAX_MAPS {
                maps.push(status.map);
            }
        }
        // Holds: any state but following and at the goal, by (state, reason).
        if (state, hold) != c.last_status {
            self.end_hold(&mut c, now);
            if state != cs::FOLLOWING && state != cs::REACHED {
                c.hold = Some((state, hold, now));
            }
            c.last_status = (state, hold);
        }
        // The status of the goal before lasts until the controller takes up
        // this one: a lasting hold counts once the controller has engaged,
        // or once a new goal would have settled.
        let fresh_status = c.engaged || now.saturating_duration_since(c.shown) > UNREACHABLE_AFTER;
        if lasting(hold) && state != cs::FOLLOWING && fresh_status {
            c.lasting_since.get_or_insert(now);
        } else {
            c.lasting_since = None;
        }
        // A goal within the noise threshold of the last one is never taken
        // up as new: the controller stays at the goal it has reached.
        let at_goal = state == cs::REACHED
            && (c.engaged || now.saturating_duration_since(c.shown) > 2 * UNREACHABLE_AFTER);
        if at_goal && c.reached_at.is_none() {
            c.reached_at = Some(now);
            c.record.error_px = error;
            self.goal_reached = true;
            self.reached += 1;
            pass.reached = Some((c.record.id, status.error_px));
        }
        let more = self.next < self.goals.len();
        if let Some(t) = c.reached_at {
            if now.saturating_duration_since(t) > HOLD_REACHED {
                self.close(c, now, t, GoalOutcome::Reached, None);
                self.last_map = 0;
                if !more && self.until_done {
                    pass.ended = Some("goal reached".into());
                }
                return pass;
            }
            self.current = Some(c);
            return pass;
        }
        let give_up = if c
            .lasting_since
            .is_some_and(|t| now.saturating_duration_since(t) >= UNREACHABLE_AFTER)
        {
            Some((GoalOutcome::Unreachable, hr::name(hold)))
        } else if now.saturating_duration_since(c.shown) >= self.timeout {
            let why = if hold == hr::NONE {
                state_name(state)
            } else {
                hr::name(hold)
            };
            Some((GoalOutcome::TimedOut, why))
        } else {
            None
        };
        c.record.error_px = error;
        if let Some((outcome, why)) = give_up {
            self.close(c, now, now, outcome, Some(why));
            self.last_map = 0;
            pass.given_up = self.records.last().cloned();
            if self.until_done && !more {
                let what = match outcome {
                    GoalOutcome::Unreachable => "goal unreachable",
                    _ => "goal timed out",
                };
                pass.ended = Some(format!("{what}: {why}"));
            }
        } else {
            self.current = Some(c);
        }
        pass
    }

    /// Closes the goal in progress at the end of the run.
    pub fn finish(&mut self, now: Instant) {
        if let Some(c) = self.current.take() {
            match c.reached_at {
                Some(t) => self.close(c, now, t, GoalOutcome::Reached, None),
                None => self.close(c, now, now, GoalOutcome::InProgress, None),
            }
        }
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
        let mut d = GoalDriver::new(vec![a, b], true, 10 * SEC);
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
        let mut d = GoalDriver::new(vec![Vec3::ZERO], true, 10 * SEC);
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

    const SEC: Duration = Duration::from_secs(1);

    fn holding(state: u32, hold: u32) -> ControllerStatus {
        ControllerStatus {
            hold,
            ..status(state, 0)
        }
    }

    #[test]
    fn a_goal_held_on_for_a_lasting_reason_is_given_up_with_it_and_the_next_shown() {
        let mut d = GoalDriver::new(vec![Vec3::ZERO, Vec3::X], false, 10 * SEC);
        let t0 = Instant::now();
        d.step(t0, &status(cs::PLANNING, 0));
        let failed = holding(cs::FAILED, hr::NO_ROUTE);
        assert!(d.step(t0 + 10 * MS, &failed).given_up.is_none());
        assert!(d.step(t0 + 300 * MS, &failed).given_up.is_none());
        let p = d.step(t0 + 411 * MS, &failed);
        let r = p.given_up.expect("given up after UNREACHABLE_AFTER");
        assert_eq!(r.outcome, GoalOutcome::Unreachable);
        assert_eq!(r.reason, Some("no collision-free route"));
        assert!(r.for_s < 1.0, "within 1 s of being shown: {}", r.for_s);
        assert_eq!(r.holds.len(), 1, "{:?}", r.holds);
        // The next goal, at once.
        let p = d.step(t0 + 412 * MS, &failed);
        assert_eq!(p.show.map(|g| g.id), Some(2));
        assert_eq!(d.attempted(), 1);
    }

    #[test]
    fn a_named_scenario_ends_on_an_unreachable_goal_saying_why() {
        let mut d = GoalDriver::new(vec![Vec3::ZERO], true, 10 * SEC);
        let t0 = Instant::now();
        let unseen = holding(cs::IDLE, hr::GOAL_UNSEEN);
        d.step(t0, &unseen);
        // Not engaged: the old status lasts up to UNREACHABLE_AFTER, then
        // the reason counts for UNREACHABLE_AFTER more.
        assert!(d.step(t0 + 500 * MS, &unseen).ended.is_none());
        let p = d.step(t0 + 900 * MS, &unseen);
        assert_eq!(
            p.ended.as_deref(),
            Some("goal unreachable: no map sees the goal")
        );
    }

    #[test]
    fn a_stale_camera_or_a_settling_goal_is_waited_for_until_the_timeout() {
        let mut d = GoalDriver::new(vec![Vec3::ZERO], true, 2 * SEC);
        let t0 = Instant::now();
        d.step(t0, &status(cs::FOLLOWING, 1));
        let stale = holding(cs::HOLDING, hr::CAMERA_STALE);
        assert!(d.step(t0 + 1500 * MS, &stale).ended.is_none());
        let p = d.step(t0 + 2001 * MS, &stale);
        assert_eq!(
            p.ended.as_deref(),
            Some("goal timed out: a camera is stale")
        );
        assert_eq!(d.records[0].outcome, GoalOutcome::TimedOut);
    }

    #[test]
    fn a_long_hold_without_a_reason_is_counted() {
        let mut d = GoalDriver::new(vec![Vec3::ZERO], false, 10 * SEC);
        let t0 = Instant::now();
        d.step(t0, &status(cs::FOLLOWING, 1));
        d.step(t0 + MS, &holding(cs::HOLDING, hr::NONE));
        d.step(t0 + 1200 * MS, &status(cs::FOLLOWING, 1));
        assert_eq!(d.unexplained_holds, 1);
        d.finish(t0 + 1300 * MS);
        assert_eq!(d.records[0].outcome, GoalOutcome::InProgress);
        assert_eq!(d.attempted(), 0);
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
