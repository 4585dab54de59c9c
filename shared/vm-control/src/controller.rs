//! The controller's cycle step: a state machine that turns one cycle's
//! sightings (and the arm's joint angles) into one joint command. It never
//! plans on the cycle thread: when a new goal appears it asks for a route
//! ([`Step::request`]) and holds until [`Controller::on_route`] hands one
//! over.
//!
//! Following a route, the command ramps in a straight line in joint space
//! towards the map's output for the next mid-target, at most
//! `max_step_rad` per cycle; once the arm has settled there, visual
//! feedback corrections (Eq. 10) follow, then the next mid-target. When the
//! active map's cameras give no usable sighting of the end effector (a
//! stale camera, a hidden marker) the command freezes: no motion from stale
//! data.

use crate::route::{Failure, Route, TOP};
use std::sync::Arc;
use vm_cell::{Sighting, MAX_JOINTS, NUM_CAMERAS};
use vm_som::{InVec, JointVec, Map, OutputParams, Ranking};

/// At a handover between maps, at most this many mid-targets in a row may
/// lack a counterpart in the other map's space.
const MAX_SKIPPED: usize = 2;

/// What the controller does, as reported in its heartbeat.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// No goal seen yet.
    Idle,
    /// Waiting for a route.
    Planning,
    /// Following a route.
    Following,
    /// At the goal.
    Reached,
    /// No usable observation: command frozen.
    Holding,
    /// No route could be planned; command frozen.
    Failed,
}

/// Why the controller holds its command, reported with its [`Mode`]: every
/// hold has one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hold {
    /// Not holding: planning, following, or at the goal.
    None,
    /// No camera sees a target.
    NoGoal,
    /// A new goal is in view, but its view has not held still for the
    /// settle time yet.
    GoalSettling,
    /// A new goal is in view, but no map sees it whole (a map needs its
    /// front camera and the top camera).
    GoalUnseen,
    /// No map sees the end effector whole, and no camera is stale.
    EndEffectorUnseen,
    /// The planner found no collision-free route.
    NoRoute,
    /// Planning failed otherwise (the planner thread logs its error).
    PlanFailed,
    /// A camera the controller needs is stale (its frames do not come).
    CameraStale,
    /// The arm does not settle on the command (a joint limit, the servo
    /// refusing it) for [`UNSETTLED_CYCLES`].
    ArmNotFollowing,
}

/// The arm has not settled on a still command for this many cycles: it
/// does not follow (1 s at 1 kHz; settling takes a few cycles).
pub const UNSETTLED_CYCLES: u32 = 1000;

impl Hold {
    /// The hold for a route that could not be planned.
    pub fn of_failure(f: Failure) -> Self {
        match f {
            Failure::GoalUnseen => Self::GoalUnseen,
            Failure::EndEffectorUnseen => Self::EndEffectorUnseen,
            Failure::NoRoute => Self::NoRoute,
            Failure::Failed => Self::PlanFailed,
        }
    }
}

/// Settings of the cycle step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlParams {
    /// Eq. (2)–(3).
    pub output: OutputParams,
    /// Feedback corrections at each mid-target (at least 3 at the goal).
    pub feedback_steps: usize,
    /// The goal counts as reached within this image error, px.
    pub reach_tolerance_px: f64,
    /// Largest change of any joint's command per cycle, rad.
    pub max_step_rad: f64,
    /// The arm has settled on its command within this, rad.
    pub settle_rad: f64,
    /// A target sighting that moves this far is a new goal, px.
    pub goal_change_px: f64,
    /// A new goal is planned for once its view has held still for this
    /// many cycles: the same cameras see it, each within `goal_change_px`.
    pub goal_settle_cycles: u32,
}

/// One cycle's input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensed {
    /// End-effector sightings per camera that may be used (seen whole,
    /// camera not stale).
    pub end_effector: [Sighting; NUM_CAMERAS],
    /// Target sightings per camera that may be used.
    pub target: [Sighting; NUM_CAMERAS],
    /// The arm's joint angles, rad (entries past the joint count are 0).
    pub joint_rad: [f64; MAX_JOINTS],
    /// Which cameras delivered their frame this cycle (not stale).
    pub fresh: [bool; NUM_CAMERAS],
    /// Target sightings per camera, whole or partly hidden (a partial
    /// centroid is off by up to the marker's radius: planned towards only
    /// until the marker shows whole, never reached on).
    pub target_any: [Sighting; NUM_CAMERAS],
}

/// A route request for the planner thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteRequest {
    /// Request number (the reply must carry it).
    pub id: u64,
    /// Where the end effector is, per camera.
    pub from: [Sighting; NUM_CAMERAS],
    /// Where the goal is, per camera.
    pub to: [Sighting; NUM_CAMERAS],
    /// Not to the goal, which no map sees whole: out of its way
    /// ([`crate::route::plan_aside`]).
    pub aside: bool,
}

/// One cycle's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// The joint command, rad.
    pub joint_rad: [f64; MAX_JOINTS],
    /// The map in use (1 or 2), 0 when none.
    pub map: u32,
    /// What the controller is doing.
    pub mode: Mode,
    /// Why it holds, if it does.
    pub hold: Hold,
    /// Image error to the goal in the active map's cameras, px (NaN when
    /// unknown): the larger of the two cameras' distances.
    pub error_px: f64,
    /// A route to plan, to be handed to the planner thread.
    pub request: Option<RouteRequest>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Ramping to `aim` (the map's output for the mid-target).
    Moving,
    /// `k` feedback corrections done.
    Correcting(usize),
}

/// The controller. Allocates nothing per cycle.
pub struct Controller {
    maps: Arc<[Map; 2]>,
    n_joints: usize,
    params: ControlParams,
    ranking: Ranking,
    initialized: bool,
    command: [f64; MAX_JOINTS],
    aim: [f64; MAX_JOINTS],
    mode: Mode,
    route: Option<Route>,
    leg: usize,
    mid: usize,
    phase: Phase,
    goal_view: Option<[Sighting; NUM_CAMERAS]>,
    pending: Option<u64>,
    next_id: u64,
    error_px: f64,
    last_jump_rad: f64,
    switches: u64,
    /// The target's view a steady run began with, and the run's length.
    steady: ([Sighting; NUM_CAMERAS], u32),
    /// Cycles each camera has been stale in a row.
    stale_for: [u32; NUM_CAMERAS],
    /// The map the current leg was planned with (a handover is undone once
    /// it sees the end effector again).
    planned_map: Option<usize>,
    hold: Hold,
    /// The goal has moved to where the controller cannot act on it: the
    /// old route is not followed any further.
    goal_lost: bool,
    /// The route's goal was planned from a partly hidden sighting: it is
    /// replanned as soon as a map sees the goal whole, and never reached.
    goal_partial: bool,
    /// Cycles the arm has not settled on a command that no longer moves.
    unsettled: u32,
    /// Routes out of the way of the current goal so far.
    asides: u32,
    /// Cycles in a row the planned map has seen the end effector while the
    /// other one drives.
    planned_seen_for: u32,
    /// Handovers between the maps at the current mid-target.
    mid_handovers: u32,
    /// Cycles in a row the active map has not seen the end effector.
    hidden_for: u32,
    /// The image error at the goal when the marker last showed, px.
    goal_err_px: f64,
    /// The goal's view (whole or partly) when the last route out of its
    /// way was asked for.
    aside_view: [Sighting; NUM_CAMERAS],
}

/// A marker hidden (not stale) this many cycles in a row is gone on
/// without, before the other map takes over.
const HIDDEN_GRACE_CYCLES: u32 = 5;

/// At one mid-target the maps hand over at most this often; then the
/// active map goes on without sight (see `follow`).
const MAX_MID_HANDOVERS: u32 = 2;

/// The planned map takes back over once it has seen the end effector for
/// this many cycles in a row.
const HAND_BACK_AFTER_CYCLES: u32 = 50;

/// At most this many routes out of the way of one goal no map sees.
const MAX_ASIDES: u32 = 2;

/// The end effector's position is predicted from the joint angles
/// ([`Map::predict_input`]) only this close to a neuron's pose, rad.
const PREDICT_WITHIN_RAD: f64 = 0.2;

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Two views of a target compared in the cameras that saw it in both:
/// (some camera sees it within `tol` of before, some sees it farther).
fn compare(was: &[Sighting; NUM_CAMERAS], now: &[Sighting; NUM_CAMERAS], tol: f64) -> (bool, bool) {
    let (mut agree, mut differ) = (false, false);
    for c in 0..NUM_CAMERAS {
        if let (Some(a), Some(b)) = (was[c], now[c]) {
            if dist(a, b) > tol {
                differ = true;
            } else {
                agree = true;
            }
        }
    }
    (agree, differ)
}

impl Controller {
    /// A controller over the two maps for an arm of `n_joints` joints.
    pub fn new(maps: Arc<[Map; 2]>, n_joints: usize, params: ControlParams) -> Self {
        let cap = maps[0].len().max(maps[1].len());
        Self {
            maps,
            n_joints,
            params,
            ranking: Ranking::with_capacity(cap),
            initialized: false,
            command: [0.0; MAX_JOINTS],
            aim: [0.0; MAX_JOINTS],
            mode: Mode::Idle,
            route: None,
            leg: 0,
            mid: 0,
            phase: Phase::Moving,
            goal_view: None,
            pending: None,
            next_id: 1,
            error_px: f64::NAN,
            last_jump_rad: 0.0,
            switches: 0,
            steady: ([None; NUM_CAMERAS], 0),
            stale_for: [0; NUM_CAMERAS],
            planned_map: None,
            hold: Hold::None,
            goal_lost: false,
            goal_partial: false,
            unsettled: 0,
            asides: 0,
            planned_seen_for: 0,
            mid_handovers: 0,
            hidden_for: 0,
            goal_err_px: f64::INFINITY,
            aside_view: [None; NUM_CAMERAS],
        }
    }

    /// Why it holds.
    pub fn hold(&self) -> Hold {
        self.hold
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The largest joint jump at the last changeover between maps, rad.
    pub fn last_changeover_jump_rad(&self) -> f64 {
        self.last_jump_rad
    }

    /// Replans with the other map after the active one lost sight.
    pub fn map_switches(&self) -> u64 {
        self.switches
    }

    /// Does the route lead to the goal as seen partly (hidden in part by
    /// the arm or the other marker)? It is replanned once the goal shows
    /// whole, and never counted reached.
    pub fn goal_partial(&self) -> bool {
        self.goal_partial
    }

    /// The route being followed.
    pub fn route(&self) -> Option<&Route> {
        self.route.as_ref()
    }

    /// Is `now` a different goal from the one planned for? Some camera sees
    /// the target whole, and either a camera that saw the planned goal sees
    /// it elsewhere, or none that saw it confirms it is still there.
    fn goal_moved(&self, now: &[Sighting; NUM_CAMERAS]) -> bool {
        if now.iter().all(Option::is_none) {
            return false;
        }
        let Some(g) = &self.goal_view else {
            return true;
        };
        let (agree, differ) = compare(g, now, self.params.goal_change_px);
        // No camera in common: a new goal only if it can be planned for now
        // (two views a map saw share the top camera, which decides then);
        // else a marker flickering whole and partial in the front cameras
        // would replan the route over and over.
        differ || !agree && self.plannable(now)
    }

    /// Does a camera that saw the goal (whole or partly) when the last
    /// route out of its way, or towards its partial view, was asked for see
    /// it elsewhere now? Partial centroids shift with what hides them: the
    /// threshold is 6× the goal change.
    fn aside_goal_differs(&self, now: &[Sighting; NUM_CAMERAS]) -> bool {
        // Two partial views of one goal, hidden by different parts of the
        // arm, were measured 12 px apart.
        compare(&self.aside_view, now, 6.0 * self.params.goal_change_px).1
    }

    /// Is a partial view of a target not the goal last planned for, nor the
    /// one last stepped aside from (each within the 6× tolerance of partial
    /// views)? The reached goal, covered in part by the end effector's
    /// marker at it, is the same goal.
    fn partial_view_is_new(&self, now: &[Sighting; NUM_CAMERAS]) -> bool {
        let tol = 6.0 * self.params.goal_change_px;
        let differs = |was: &[Sighting; NUM_CAMERAS]| {
            let (agree, differ) = compare(was, now, tol);
            differ || !agree
        };
        self.goal_view.as_ref().is_none_or(differs) && differs(&self.aside_view)
    }

    /// Does a camera that saw the planned goal see the target elsewhere?
    fn goal_differs(&self, now: &[Sighting; NUM_CAMERAS]) -> bool {
        self.goal_view
            .is_none_or(|g| compare(&g, now, self.params.goal_change_px).1)
    }

    /// Can a route be planned to `v`: does a map see all of it that it
    /// reads, or do both front cameras see it whole (the planner completes
    /// the top camera's view from theirs through the database)?
    fn plannable(&self, v: &[Sighting; NUM_CAMERAS]) -> bool {
        self.seen_by_a_map(v) || v[..TOP].iter().all(Option::is_some)
    }

    /// Does some map see all of `v` it reads, whole?
    fn seen_by_a_map(&self, v: &[Sighting; NUM_CAMERAS]) -> bool {
        self.maps.iter().any(|m| m.input_from(v).is_some())
    }

    /// Has the target's view held still for the settle time? Which cameras
    /// see a new goal changes in its first cycles (a frame that missed its
    /// deadline, a tracker still finding the marker in one camera), and a
    /// route planned from such a cycle would differ (another front camera,
    /// another map, no goal for the other map).
    ///
    /// Only cycles in which every camera delivered count: a stale camera
    /// sees nothing, like one whose tracker has not found the marker yet,
    /// and its tracker does not search while no frame comes. A camera
    /// stale for longer than the settle time is taken as down; it sees
    /// nothing steadily and no longer holds the goal up.
    fn goal_settled(&mut self, now: &[Sighting; NUM_CAMERAS], fresh: &[bool; NUM_CAMERAS]) -> bool {
        let settle = self.params.goal_settle_cycles;
        for (k, &f) in self.stale_for.iter_mut().zip(fresh) {
            *k = if f { 0 } else { k.saturating_add(1) };
        }
        let counts = (0..NUM_CAMERAS).all(|c| fresh[c] || self.stale_for[c] > settle);
        let tol = self.params.goal_change_px;
        let same = (0..NUM_CAMERAS).all(|c| match (self.steady.0[c], now[c]) {
            (Some(a), Some(b)) => dist(a, b) <= tol,
            (None, None) => true,
            _ => false,
        });
        if !same {
            self.steady = (*now, 0);
        } else if counts {
            self.steady.1 = self.steady.1.saturating_add(1);
        }
        self.steady.1 >= settle
    }

    fn active_map(&self) -> Option<usize> {
        let r = self.route.as_ref()?;
        Some(r.legs.get(self.leg)?.map)
    }

    fn mid_target(&self) -> Option<InVec> {
        let r = self.route.as_ref()?;
        let q = r.legs.get(self.leg)?.mids.get(self.mid)?;
        Some(InVec::new(q[0], q[1], q[2], q[3]))
    }

    fn goal_target(&self) -> Option<(usize, InVec)> {
        let r = self.route.as_ref()?;
        let leg = r.legs.last()?;
        let q = leg.mids.last()?;
        Some((leg.map, InVec::new(q[0], q[1], q[2], q[3])))
    }

    fn set_aim_from_output(&mut self) {
        let (Some(m), Some(u)) = (self.active_map(), self.mid_target()) else {
            return;
        };
        let out = self.maps[m].output(&u, &self.params.output, &mut self.ranking);
        self.aim[..self.n_joints].copy_from_slice(&out.theta_rad.as_slice()[..self.n_joints]);
        self.phase = Phase::Moving;
    }

    /// Moves `command` towards `aim` by at most the step; true once there.
    fn ramp(&mut self) -> bool {
        let n = self.n_joints;
        let span = (0..n)
            .map(|j| (self.aim[j] - self.command[j]).abs())
            .fold(0.0, f64::max);
        if span <= self.params.max_step_rad {
            self.command[..n].copy_from_slice(&self.aim[..n]);
            return true;
        }
        let f = self.params.max_step_rad / span;
        for j in 0..n {
            self.command[j] += f * (self.aim[j] - self.command[j]);
        }
        false
    }

    fn settled(&self, joint_rad: &[f64; MAX_JOINTS]) -> bool {
        (0..self.n_joints).all(|j| (joint_rad[j] - self.command[j]).abs() <= self.params.settle_rad)
    }

    /// A route from where the end effector is seen now to the goal as seen
    /// now; the command holds while it is planned.
    fn ask_route(
        &mut self,
        from: [Sighting; NUM_CAMERAS],
        to: [Sighting; NUM_CAMERAS],
        partial: bool,
    ) -> RouteRequest {
        let id = self.next_id;
        self.next_id += 1;
        self.pending = Some(id);
        self.goal_view = Some(to);
        self.mode = Mode::Planning;
        self.hold = Hold::None;
        self.goal_lost = false;
        self.goal_partial = partial;
        if partial {
            self.aside_view = to;
        }
        self.unsettled = 0;
        self.goal_err_px = f64::INFINITY;
        self.aim = self.command;
        RouteRequest {
            id,
            from,
            to,
            aside: false,
        }
    }

    /// A route out of the way of the goal no map sees (`view`: where the
    /// cameras that see it do), to look again from there; the goal is then
    /// handled as one seen partly (replanned once seen whole).
    fn ask_aside(&mut self, from: [Sighting; NUM_CAMERAS], s: &Sensed) -> RouteRequest {
        let mut r = self.ask_route(from, s.target_any, true);
        // The goal as a new goal is judged: by its whole sightings.
        self.goal_view = Some(s.target);
        r.aside = true;
        self.asides += 1;
        self.aside_view = s.target_any;
        r
    }

    /// Where the end effector is, per camera: as seen, and where a camera
    /// does not see it whole, as the map that predicts best expects it at
    /// the arm's joint angles (a marker hidden by the arm itself). `None`
    /// if no map then sees it.
    fn end_effector_or_predicted(&self, s: &Sensed) -> Option<[Sighting; NUM_CAMERAS]> {
        if self.seen_by_a_map(&s.end_effector) {
            return Some(s.end_effector);
        }
        let mut theta = JointVec::zeros();
        theta.as_mut_slice()[..self.n_joints].copy_from_slice(&s.joint_rad[..self.n_joints]);
        let (m, (u, d)) = (0..2)
            .map(|m| (m, self.maps[m].predict_input(&theta)))
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?;
        if d > PREDICT_WITHIN_RAD {
            return None;
        }
        let mut v = s.end_effector;
        for (k, &c) in self.maps[m].cameras().iter().enumerate() {
            if v[c].is_none() {
                v[c] = Some([u[2 * k], u[2 * k + 1]]);
            }
        }
        self.seen_by_a_map(&v).then_some(v)
    }

    /// One cycle.
    pub fn step(&mut self, s: &Sensed) -> Step {
        let n = self.n_joints;
        if !self.initialized {
            self.command[..n].copy_from_slice(&s.joint_rad[..n]);
            self.aim = self.command;
            self.initialized = true;
        }
        let mut request = None;
        let settled = self.goal_settled(&s.target, &s.fresh);
        // Holding on a goal no map sees, a new goal seen only partly is a
        // new goal too (elsewhere by more than the partial centroids shift);
        // so is the first goal, or one after a goal reached, seen only
        // partly (the arm at its start or its last goal in front of it).
        let idle = matches!(self.mode, Mode::Idle | Mode::Reached);
        let moved_partly = s.target.iter().all(Option::is_none)
            && (self.mode == Mode::Holding
                && matches!(self.hold, Hold::GoalUnseen | Hold::GoalSettling)
                && self.aside_goal_differs(&s.target_any)
                || idle
                    && s.target_any.iter().any(Option::is_some)
                    && self.partial_view_is_new(&s.target_any));
        let moved = self.pending.is_none() && (self.goal_moved(&s.target) || moved_partly);
        if moved && !settled {
            self.hold = Hold::GoalSettling;
        } else if moved {
            // A goal partly hidden (by the arm, the other marker) is
            // planned towards as seen, and replanned once seen whole.
            let (goal, partial) = if self.plannable(&s.target) {
                (Some(s.target), false)
            } else {
                (
                    self.seen_by_a_map(&s.target_any).then_some(s.target_any),
                    true,
                )
            };
            let stale = self.sight_loss(&s.fresh) == Hold::CameraStale;
            if self.goal_differs(&s.target) || self.aside_goal_differs(&s.target_any) {
                self.asides = 0; // a new goal
            }
            let from = self.end_effector_or_predicted(s);
            let seen_at_all = s.target_any.iter().any(Option::is_some);
            match (goal, from) {
                (None, Some(from)) if seen_at_all && !stale && self.asides < MAX_ASIDES => {
                    request = Some(self.ask_aside(from, s));
                }
                (None, _) => {
                    self.lose_goal(Hold::GoalUnseen);
                    self.aside_view = s.target_any; // the goal given up on
                }
                (Some(_), None) if stale => self.lose_goal(Hold::CameraStale),
                (Some(_), None) => self.lose_goal(Hold::EndEffectorUnseen),
                (Some(g), Some(from)) => request = Some(self.ask_route(from, g, partial)),
            }
        } else if self.goal_partial
            && self.pending.is_none()
            && settled
            && self.plannable(&s.target)
        {
            // The goal planned from a partial view shows whole: replan
            // towards it from here.
            if let Some(from) = self.end_effector_or_predicted(s) {
                request = Some(self.ask_route(from, s.target, false));
            }
        } else if self.goal_partial
            && self.pending.is_none()
            && settled
            && self.mode == Mode::Holding
            && self.hold == Hold::GoalUnseen
            && self.asides < MAX_ASIDES
            && s.target_any.iter().any(Option::is_some)
        {
            // Out of the way, and still no map sees the goal: once more,
            // from here.
            if let Some(from) = self.end_effector_or_predicted(s) {
                request = Some(self.ask_aside(from, s));
            }
        } else if self.mode == Mode::Idle {
            self.hold = if s.target_any.iter().any(Option::is_some) {
                Hold::GoalUnseen // found, but only partly hidden
            } else {
                Hold::NoGoal
            };
        }
        if request.is_none() && self.pending.is_none() {
            self.complete_alt_goal(&s.target);
        }
        let on_route = !self.goal_lost && self.route.is_some();
        if on_route && (self.mode == Mode::Following || self.mode == Mode::Holding) {
            self.follow(s);
        }
        // The active map has lost sight (a camera is stale or the marker
        // hidden). If the other map sees the end effector and knows the rest
        // of the planned path (through the database), it takes over at once;
        // else, if it sees the end effector and the goal, it replans from
        // here; otherwise the command stays frozen.
        let may_hand_over =
            self.mid_handovers < MAX_MID_HANDOVERS || self.hold == Hold::CameraStale;
        if request.is_none()
            && self.mode == Mode::Holding
            && !self.goal_lost
            && self.pending.is_none()
            && may_hand_over
            && self.hand_over(s)
        {
            self.switches += 1;
        }
        // Back to the planned map once it sees the end effector again: the
        // handover is a fallback, and one dropped frame must not leave the
        // arm on the other map for the rest of the leg.
        // It must have seen it for a while first: a marker at the edge of
        // the obstacle's or a link's silhouette flickers between whole and
        // partial, and handing over on every flicker re-aims the arm every
        // cycle, so that it never settles.
        if request.is_none() && self.mode == Mode::Following && self.pending.is_none() {
            if let (Some(active), Some(planned)) = (self.active_map(), self.planned_map) {
                let sees = self.maps[planned].input_from(&s.end_effector).is_some();
                self.planned_seen_for = if active != planned && sees {
                    self.planned_seen_for.saturating_add(1)
                } else {
                    0
                };
                if self.planned_seen_for > HAND_BACK_AFTER_CYCLES {
                    self.planned_seen_for = 0;
                    self.hand_over(s);
                }
            }
        }
        if request.is_none()
            && self.mode == Mode::Holding
            && !self.goal_lost
            && self.pending.is_none()
        {
            if let Some(active) = self.active_map() {
                let other = 1 - active;
                let sees = |v: &[Sighting; NUM_CAMERAS]| self.maps[other].input_from(v).is_some();
                if sees(&s.end_effector) && sees(&s.target) {
                    self.switches += 1;
                    request = Some(self.ask_route(s.end_effector, s.target, false));
                }
            }
        }
        self.error_px = match self.goal_target() {
            Some((m, u)) => match self.maps[m].input_from(&s.end_effector) {
                Some(v) => {
                    let c = [u[0] - v[0], u[1] - v[1], u[2] - v[2], u[3] - v[3]];
                    (c[0].hypot(c[1])).max(c[2].hypot(c[3]))
                }
                None => f64::NAN,
            },
            None => f64::NAN,
        };
        Step {
            joint_rad: self.command,
            map: self.active_map().map_or(0, |m| m as u32 + 1),
            mode: self.mode,
            hold: self.hold,
            error_px: self.error_px,
            request,
        }
    }

    /// The goal has moved where it cannot be acted on (`why`): hold here,
    /// and follow the old route no further.
    fn lose_goal(&mut self, why: Hold) {
        self.mode = Mode::Holding;
        self.hold = why;
        self.goal_lost = true;
        self.aim = self.command;
    }

    /// Why the active map's cameras give no sighting: a stale camera, or
    /// the marker hidden.
    fn sight_loss(&self, fresh: &[bool; NUM_CAMERAS]) -> Hold {
        let cams = match self.active_map() {
            Some(m) => self.maps[m].cameras(),
            None => [0, 1], // planning needs a front camera and the top
        };
        let stale = cams.iter().chain(&[TOP]).any(|&c| !fresh[c]);
        if stale {
            Hold::CameraStale
        } else {
            Hold::EndEffectorUnseen
        }
    }

    /// The goal in the other map's space, if the route's last leg lacks it
    /// (one of that map's cameras did not see the goal whole when the route
    /// was planned: stale that cycle, or the marker partly hidden) and it is
    /// seen now, where the leg's own map sees it at the planned goal (so not
    /// a goal that has moved and is about to be planned for). Without it a
    /// lost camera could not be handed over.
    fn complete_alt_goal(&mut self, target: &[Sighting; NUM_CAMERAS]) {
        let tol = self.params.goal_change_px;
        let Some(leg) = self.route.as_mut().and_then(|r| r.legs.last_mut()) else {
            return;
        };
        let (Some(None), Some(g)) = (leg.alt_mids.last(), leg.mids.last()) else {
            return;
        };
        let here = self.maps[leg.map].input_from(target);
        let unmoved = here.is_some_and(|u| {
            dist([u[0], u[1]], [g[0], g[1]]) <= tol && dist([u[2], u[3]], [g[2], g[3]]) <= tol
        });
        if let (true, Some(v)) = (unmoved, self.maps[1 - leg.map].input_from(target)) {
            if let Some(last) = leg.alt_mids.last_mut() {
                *last = Some([v[0], v[1], v[2], v[3]]);
            }
        }
    }

    /// Switches the current leg to the other map if that map sees the end
    /// effector and every remaining mid-target has a counterpart in its
    /// space; true if it did. No allocation: the two sets of mid-targets
    /// swap in place.
    /// Could the other map take the current leg over: does it see the end
    /// effector, and does every remaining mid-target (but at most
    /// `MAX_SKIPPED` in a row) have a counterpart in its space?
    fn can_hand_over(&self, s: &Sensed) -> bool {
        let Some(active) = self.active_map() else {
            return false;
        };
        if self.maps[1 - active].input_from(&s.end_effector).is_none() {
            return false;
        }
        let Some(leg) = self.route.as_ref().and_then(|r| r.legs.get(self.leg)) else {
            return false;
        };
        let n = leg.mids.len();
        if leg.alt_mids.len() != n || leg.alt_mids[n - 1].is_none() {
            return false;
        }
        // A mid-target the other map's cameras did not see when it was
        // learned is skipped for the next one, but no more than
        // MAX_SKIPPED in a row: the mid-targets are a few pixels apart, and
        // the path between the rest stays close to the planned one.
        let mut gap = 0;
        for a in &leg.alt_mids[self.mid..] {
            gap = if a.is_none() { gap + 1 } else { 0 };
            if gap > MAX_SKIPPED {
                return false;
            }
        }
        true
    }

    fn hand_over(&mut self, s: &Sensed) -> bool {
        if !self.can_hand_over(s) {
            return false;
        }
        let Some(active) = self.active_map() else {
            return false;
        };
        let other = 1 - active;
        let (leg_i, mid) = (self.leg, self.mid);
        let Some(leg) = self.route.as_mut().and_then(|r| r.legs.get_mut(leg_i)) else {
            return false;
        };
        let n = leg.mids.len();
        let mut next = leg.alt_mids[n - 1].expect("checked above");
        for i in (mid..n).rev() {
            let alt = leg.alt_mids[i].unwrap_or(next);
            next = alt;
            leg.alt_mids[i] = Some(leg.mids[i]);
            leg.mids[i] = alt;
        }
        leg.map = other;
        self.mid_handovers += 1;
        self.set_aim_from_output();
        self.mode = Mode::Following;
        true
    }

    fn follow(&mut self, s: &Sensed) {
        let Some(m) = self.active_map() else {
            return;
        };
        let v = self.maps[m].input_from(&s.end_effector);
        self.hidden_for = if v.is_none() {
            self.hidden_for.saturating_add(1)
        } else {
            0
        };
        let why = self.sight_loss(&s.fresh);
        // A marker hidden for a cycle or two (on the edge of a silhouette)
        // is no lost camera: go on a few cycles before handing over. A
        // stale camera is handed over at once.
        let brief = why != Hold::CameraStale && self.hidden_for <= HIDDEN_GRACE_CYCLES;
        if v.is_none() && !brief {
            // The other map sees the end effector and can drive the rest
            // of the leg, or sees it and the goal and can replan from here.
            let other = &self.maps[1 - m];
            let replan = other.input_from(&s.end_effector).is_some()
                && other.input_from(&s.target).is_some();
            let other_takes =
                self.mid_handovers < MAX_MID_HANDOVERS && (self.can_hand_over(s) || replan);
            if why == Hold::CameraStale || other_takes {
                // No motion from stale data; or the other map sees the end
                // effector and takes over (below, in `step`).
                self.mode = Mode::Holding;
                self.hold = why;
                return;
            }
            // Every frame is fresh and no map sees the marker (the arm
            // hides it from a camera), or the maps have handed over at this
            // mid-target before (the marker on the edge of a silhouette,
            // each map's pose hiding it from the other's camera). Go on
            // along the planned mid-targets
            // (each a map output on the collision-free path), without the
            // corrections that need a sighting; at the goal, hold.
        }
        self.mode = Mode::Following;
        self.hold = if v.is_some() {
            Hold::None
        } else {
            Hold::EndEffectorUnseen
        };
        if !self.ramp() {
            self.unsettled = 0;
            return;
        }
        if !self.settled(&s.joint_rad) {
            self.unsettled += 1;
            if self.unsettled > UNSETTLED_CYCLES {
                self.lose_goal(Hold::ArmNotFollowing);
            }
            return;
        }
        self.unsettled = 0;
        if v.is_none() && brief {
            return; // settled; wait a cycle or two for the marker
        }
        let legs = self.route.as_ref().map_or(0, |r| r.legs.len());
        let mids = self
            .route
            .as_ref()
            .map_or(0, |r| r.legs[self.leg].mids.len());
        let at_goal = self.leg + 1 == legs && self.mid + 1 == mids;
        let needed = if at_goal {
            self.params.feedback_steps.max(3)
        } else {
            self.params.feedback_steps
        };
        let done = match self.phase {
            Phase::Moving => 0,
            Phase::Correcting(k) => k,
        };
        let u = self.mid_target().expect("a route is being followed");
        let more = match v {
            // At the goal, measured within the tolerance the last time the
            // marker showed, and corrected since: reached.
            None if at_goal
                && done > 0
                && !self.goal_partial
                && self.goal_err_px <= self.params.reach_tolerance_px =>
            {
                false
            }
            None if at_goal => {
                self.mode = Mode::Holding;
                return;
            }
            None => false, // on to the next mid-target without corrections
            Some(v) => {
                let err = {
                    let d = u - v;
                    d[0].hypot(d[1]).max(d[2].hypot(d[3]))
                };
                // A goal planned from a partial view is never reached on:
                // its centroid is off.
                let reached =
                    at_goal && !self.goal_partial && err <= self.params.reach_tolerance_px;
                if at_goal {
                    self.goal_err_px = err;
                }
                // At the goal, keep correcting until within tolerance (up
                // to 4× the configured corrections); on the way, the
                // configured number.
                let more = if at_goal {
                    !reached && done < 4 * needed.max(1) || done < needed
                } else {
                    done < needed
                };
                if more {
                    let mut t0 = JointVec::zeros();
                    t0.as_mut_slice()[..self.n_joints]
                        .copy_from_slice(&s.joint_rad[..self.n_joints]);
                    let t1 = self.maps[m].feedback_step(
                        &u,
                        &t0,
                        &v,
                        &self.params.output,
                        &mut self.ranking,
                    );
                    self.aim[..self.n_joints].copy_from_slice(&t1.as_slice()[..self.n_joints]);
                    self.phase = Phase::Correcting(done + 1);
                }
                if !more && at_goal && self.goal_partial {
                    // At a goal seen only partly: it never showed whole.
                    self.mode = Mode::Holding;
                    self.hold = Hold::GoalUnseen;
                    return;
                }
                more
            }
        };
        if more {
            return;
        }
        if at_goal {
            self.mode = Mode::Reached;
            self.asides = 0;
            return;
        }
        self.mid_handovers = 0;
        if self.mid + 1 < mids {
            self.mid += 1;
        } else {
            // Changeover: the next leg's map takes over from here.
            self.leg += 1;
            self.mid = 0;
            self.planned_map = self.active_map();
            let before = self.command;
            self.set_aim_from_output();
            self.last_jump_rad = (0..self.n_joints)
                .map(|j| (self.aim[j] - before[j]).abs())
                .fold(0.0, f64::max);
            return;
        }
        self.set_aim_from_output();
    }

    /// Hands over the planner's answer to request `id`; returns the route it
    /// replaces, for the caller to drop off the cycle thread.
    pub fn on_route(&mut self, id: u64, result: Result<Route, Failure>) -> Option<Route> {
        if self.pending != Some(id) {
            return result.ok();
        }
        self.pending = None;
        match result {
            Ok(route) if route.legs.iter().all(|l| !l.mids.is_empty()) => {
                let old = self.route.replace(route);
                self.leg = 0;
                self.mid = 0;
                self.mid_handovers = 0;
                self.planned_map = self.active_map();
                self.set_aim_from_output();
                self.mode = Mode::Following;
                self.hold = Hold::None;
                old
            }
            Ok(route) => {
                // A leg without mid-targets: nothing to follow. The old
                // route stays, unfollowed (goal_lost), to be replaced.
                self.fail(Hold::PlanFailed);
                Some(route)
            }
            Err(f) => {
                self.fail(Hold::of_failure(f));
                self.route.take()
            }
        }
    }
}

impl Controller {
    fn fail(&mut self, why: Hold) {
        self.mode = Mode::Failed;
        self.hold = why;
        self.aim = self.command;
        self.goal_lost = true;
    }
}

/// Where the controller stands, for tests and figures.
impl core::fmt::Debug for Controller {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Controller")
            .field("mode", &self.mode)
            .field("leg", &self.leg)
            .field("mid", &self.mid)
            .field("phase", &self.phase)
            .finish()
    }
}
