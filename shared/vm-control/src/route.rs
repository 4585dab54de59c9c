//! Collision-free routes in image space (Section 3 of the paper): which
//! map(s), the path in which camera's image, the mid-targets along it and,
//! when no front camera sees both ends, the changeover point M.
//!
//! Works from image data only: the obstacle's region per camera (as the
//! cameras see it), the maps and the example database.

use vm_cell::{Sighting, TargetView, NUM_CAMERAS};
use vm_planner::{
    choose_middle, examples_for, mid_targets, solve, Examples, Mask, Potential, Problem,
    SolveParams, Solver,
};
use vm_som::{InVec, Map};

/// The top camera (0-based), which both maps read.
pub const TOP: usize = 2;

/// Planning settings (from the config's planner section).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteParams {
    /// The obstacle's image region is grown by this, px.
    pub margin_px: f64,
    /// Step of the descent, px.
    pub step_px: f64,
    /// Relative residual of the potential.
    pub relative_tolerance: f64,
    /// Most V-cycles.
    pub max_iterations: usize,
    /// Mid-targets this far apart along the path, px.
    pub mid_target_spacing_px: f64,
    /// Weight of the planned camera in the example match (1 = the paper).
    pub mid_target_path_weight: f64,
    /// The maps' output rule, to look at the poses a leg's mid-targets ask.
    pub output: vm_som::OutputParams,
}

/// Two consecutive mid-targets whose poses (the map's outputs) differ by
/// more than this in a joint get examples between them, rad. The arm moves
/// between them on a straight line in joint space, which the map's
/// obstacle-aware poses do not vouch for.
const MAX_MID_JUMP_RAD: f64 = 0.05;

/// Examples inserted between two mid-targets at most.
const MAX_INSERTED: usize = 8;

/// What routes need that changes rarely: the obstacle's region per camera,
/// raw and inflated, and each map's example targets.
pub struct RouteContext {
    masks: [(Mask, Mask); NUM_CAMERAS],
    examples: [Examples; 2],
    database: Vec<TargetView>,
    margin_px: f64,
}

impl RouteContext {
    /// A context from the raw obstacle regions (one per camera), the maps'
    /// cameras and the example database.
    pub fn new(
        raw: [Mask; NUM_CAMERAS],
        map_cameras: [[usize; 2]; 2],
        database: &[TargetView],
        margin_px: f64,
    ) -> Self {
        let masks = raw.map(|m| {
            let inflated = m.inflate(margin_px);
            (m, inflated)
        });
        Self {
            masks,
            examples: map_cameras.map(|c| examples_for(database, c)),
            database: database.to_vec(),
            margin_px,
        }
    }

    /// Replaces camera `cam`'s obstacle region.
    pub fn set_mask(&mut self, cam: usize, raw: Mask) {
        let inflated = raw.inflate(self.margin_px);
        self.masks[cam] = (raw, inflated);
    }

    /// Camera `cam`'s obstacle region: `(raw, inflated)`.
    pub fn masks(&self, cam: usize) -> &(Mask, Mask) {
        &self.masks[cam]
    }

    /// `v` with the top camera's view completed from the two front
    /// cameras' (both whole) through the example database
    /// ([`vm_planner::complete_view`]); `None` when they do not both see it,
    /// or it lies outside the database's reach.
    pub fn complete_top(&self, v: &[Sighting; NUM_CAMERAS]) -> Option<[Sighting; NUM_CAMERAS]> {
        if v[TOP].is_some() || v.iter().filter(|q| q.is_some()).count() != NUM_CAMERAS - 1 {
            return None;
        }
        let (done, rms) = vm_planner::complete_view(&self.database, v, COMPLETE_WITHIN_PX)?;
        (rms <= COMPLETE_RMS_PX).then_some(done)
    }
}

/// A view is completed through the database only from examples this near
/// in the two cameras that see it (4-D distance), px: about twice the
/// spacing of 15,000 examples in the default workspace.
const COMPLETE_WITHIN_PX: f64 = 40.0;

/// ... and only when the local fit explains its examples this well, px. On
/// the default cell's 10,000 test targets, with the top camera hidden, the
/// completion erred by 0.024 px median, 0.091 p95 and 0.34 px at most.
const COMPLETE_RMS_PX: f64 = 1.0;

/// One planned segment, driven with one map.
#[derive(Clone, Debug)]
pub struct Leg {
    /// Map index (0 or 1).
    pub map: usize,
    /// Camera (0-based) the path was planned in.
    pub camera: usize,
    /// Mid-targets in the map's 4-D image space, goal last.
    pub mids: Vec<[f64; 4]>,
    /// The planned image path in `camera`.
    pub path: Vec<[f64; 2]>,
    /// The potential it was planned on.
    pub potential: Potential,
    /// The same mid-targets in the other map's space, where the database
    /// knows them (every mid-target is an example target, seen by all the
    /// cameras that saw it when it was learned; the goal is as the cameras
    /// saw it): if a camera of this map dies, the other map can take over
    /// the planned path at once, without replanning.
    pub alt_mids: Vec<Option<[f64; 4]>>,
}

/// A route: one leg, or two with a changeover at `middle`.
#[derive(Clone, Debug)]
pub struct Route {
    /// The legs, in order.
    pub legs: Vec<Leg>,
    /// The changeover point M, when there are two legs.
    pub middle: Option<[Sighting; NUM_CAMERAS]>,
}

/// Why no route was planned, in the terms the controller reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// No map sees the goal whole (a map needs its front camera and the
    /// top camera).
    GoalUnseen,
    /// No map sees the end effector whole.
    EndEffectorUnseen,
    /// The obstacle's (grown) region leaves no path: the goal or the start
    /// inside it, no way round it, or no middle point clear of it.
    NoRoute,
    /// The solver or the descent failed otherwise (not converged, stalled).
    Failed,
}

impl Failure {
    /// A short phrase for logs and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GoalUnseen => "no map sees the goal",
            Self::EndEffectorUnseen => "no map sees the end effector",
            Self::NoRoute => "no collision-free route",
            Self::Failed => "planning failed",
        }
    }
}

/// A route that could not be planned: the kind, and the planner's words.
#[derive(Clone, Debug, PartialEq)]
pub struct RouteError {
    /// What kind of failure.
    pub why: Failure,
    /// The details (camera, pixel position, solver).
    pub detail: String,
}

impl RouteError {
    fn new(why: Failure, detail: impl Into<String>) -> Self {
        Self {
            why,
            detail: detail.into(),
        }
    }
}

impl core::fmt::Display for RouteError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.why.as_str(), self.detail)
    }
}

impl std::error::Error for RouteError {}

fn solve_failure(e: &vm_planner::SolveError) -> Failure {
    match e {
        vm_planner::SolveError::GoalBlocked { .. } => Failure::NoRoute,
        _ => Failure::Failed,
    }
}

fn descent_failure(e: &vm_planner::PlanError) -> Failure {
    match e {
        vm_planner::PlanError::StartBlocked { .. } | vm_planner::PlanError::Flat { .. } => {
            Failure::NoRoute
        }
        _ => Failure::Failed,
    }
}

/// Which map reads front camera `c` (and the top camera).
pub fn map_for_front(maps: &[Map; 2], c: usize) -> Option<usize> {
    (0..2).find(|&m| maps[m].cameras().contains(&c))
}

/// Plans with map `m` from `from` to `to` (both in its 4-D space), the path
/// in camera `plan_cam`.
fn plan_segment(
    ctx: &RouteContext,
    p: &RouteParams,
    m: usize,
    map: &Map,
    plan_cam: usize,
    from: &InVec,
    to: &InVec,
) -> Result<Leg, RouteError> {
    let cams = map.cameras();
    let slot = cams.iter().position(|&c| c == plan_cam).ok_or_else(|| {
        let e = format!("camera {} is not one of map {}'s", plan_cam + 1, m + 1);
        RouteError::new(Failure::Failed, e)
    })?;
    let other = 1 - slot;
    let xy = |u: &InVec, k: usize| [u[2 * k], u[2 * k + 1]];
    let (raw, inflated) = ctx.masks(plan_cam);
    let mut mask = inflated.clone();
    // The margin band (not the obstacle's own region) is cleared around the
    // start and the goal, so an end point near the obstacle can still be
    // planned from or to.
    for q in [xy(from, slot), xy(to, slot)] {
        let r = p.margin_px + 1.5;
        let (x0, y0) = (
            (q[0] - r).floor().max(0.0) as usize,
            (q[1] - r).floor().max(0.0) as usize,
        );
        let x1 = ((q[0] + r) as usize).min(mask.width() - 1);
        let y1 = ((q[1] + r) as usize).min(mask.height() - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - q[0], y as f64 + 0.5 - q[1]);
                if dx * dx + dy * dy <= r * r && !raw.get(x, y) {
                    mask.set(x, y, false);
                }
            }
        }
    }
    let at = |e: &dyn core::fmt::Display| format!("camera {}: {e}", plan_cam + 1);
    let problem =
        Problem::new(mask, xy(to, slot)).map_err(|e| RouteError::new(solve_failure(&e), at(&e)))?;
    let params = SolveParams {
        relative_tolerance: p.relative_tolerance,
        max_iterations: p.max_iterations,
        check_every: 1,
        start_px: Some(xy(from, slot)),
    };
    let (potential, _) = solve(&problem, Solver::FullMultigrid, &params)
        .map_err(|e| RouteError::new(solve_failure(&e), at(&e)))?;
    let path = potential
        .descend(xy(from, slot), p.step_px, 100_000)
        .map_err(|e| RouteError::new(descent_failure(&e), at(&e)))?;
    let goal = [to[0], to[1], to[2], to[3]];
    let mids = mid_targets(
        &path.points,
        slot,
        xy(from, other),
        xy(to, other),
        &ctx.examples[m],
        goal,
        vm_planner::MidTargetSpacing {
            spacing_px: p.mid_target_spacing_px,
            path_weight: p.mid_target_path_weight,
        },
    );
    let mids = densify(
        map,
        &p.output,
        &ctx.examples[m],
        from,
        mids,
        slot,
        p.mid_target_path_weight,
    );
    Ok(Leg {
        map: m,
        camera: plan_cam,
        mids,
        path: path.points,
        potential,
        alt_mids: Vec::new(),
    })
}

/// Where the map's poses for two consecutive mid-targets (from the start
/// `from`) differ by more than [`MAX_MID_JUMP_RAD`] in a joint, examples
/// nearest to points evenly between them (weighted as the mid-targets
/// were matched) are put between, so that the arm moves through poses the
/// map chose instead of a long straight line in joint space. The goal
/// (last) stays last.
fn densify(
    map: &Map,
    out: &vm_som::OutputParams,
    examples: &Examples,
    from: &InVec,
    mids: Vec<[f64; 4]>,
    slot: usize,
    path_weight: f64,
) -> Vec<[f64; 4]> {
    let mut ranking = vm_som::Ranking::with_capacity(map.len());
    let n = map.n_joints();
    let mut pose = |q: &[f64; 4]| {
        map.output(&InVec::new(q[0], q[1], q[2], q[3]), out, &mut ranking)
            .theta_rad
    };
    let mut weight = [1.0; 2];
    weight[slot] = path_weight;
    let mut prev = [from[0], from[1], from[2], from[3]];
    let mut prev_pose = pose(&prev);
    let mut done = Vec::with_capacity(mids.len());
    for q in mids {
        let q_pose = pose(&q);
        let jump = (0..n)
            .map(|j| (q_pose[j] - prev_pose[j]).abs())
            .fold(0.0, f64::max);
        if jump > MAX_MID_JUMP_RAD {
            let k = ((jump / MAX_MID_JUMP_RAD).ceil() as usize - 1).min(MAX_INSERTED);
            for i in 1..=k {
                let f = i as f64 / (k + 1) as f64;
                let p: [f64; 4] = std::array::from_fn(|c| prev[c] + f * (q[c] - prev[c]));
                if let Some(e) = examples.nearest_weighted(p, weight) {
                    if done.last() != Some(&e) && e != q && e != prev {
                        done.push(e);
                    }
                }
            }
        }
        done.push(q);
        prev = q;
        prev_pose = q_pose;
    }
    done
}

/// A leg with map `m` between two sets of sightings, planned in camera
/// `first` and, if that fails, in the map's other camera.
fn plan_leg(
    ctx: &RouteContext,
    p: &RouteParams,
    maps: &[Map; 2],
    m: usize,
    first: usize,
    from: &[Sighting; NUM_CAMERAS],
    to: &[Sighting; NUM_CAMERAS],
) -> Result<Leg, RouteError> {
    let cams = maps[m].cameras();
    let unseen = |why, what| {
        let e = format!("map {} does not see the segment's {what}", m + 1);
        move || RouteError::new(why, e)
    };
    let from =
        vm_som::input_from(cams, from).ok_or_else(unseen(Failure::EndEffectorUnseen, "start"))?;
    let to_4d = vm_som::input_from(cams, to).ok_or_else(unseen(Failure::GoalUnseen, "goal"))?;
    let second = if cams[0] == first { cams[1] } else { cams[0] };
    let mut leg = plan_segment(ctx, p, m, &maps[m], first, &from, &to_4d).or_else(|e1| {
        plan_segment(ctx, p, m, &maps[m], second, &from, &to_4d).map_err(|e2| {
            // Of the two cameras' failures, the one that is not "no route"
            // names a defect; both "no route" is the obstacle's doing.
            let why = if e1.why == Failure::NoRoute {
                e2.why
            } else {
                e1.why
            };
            RouteError::new(why, format!("{}; then {}", e1.detail, e2.detail))
        })
    })?;
    leg.alt_mids = alternate_mids(ctx, maps, m, &leg.mids, to);
    Ok(leg)
}

/// The mid-targets of a leg of map `m` in the other map's space: each
/// example's sightings in the other map's cameras, looked up in the
/// database (the mid-targets are copies of example points); the goal's from
/// the goal sightings.
fn alternate_mids(
    ctx: &RouteContext,
    maps: &[Map; 2],
    m: usize,
    mids: &[[f64; 4]],
    goal: &[Sighting; NUM_CAMERAS],
) -> Vec<Option<[f64; 4]>> {
    let (cams, other) = (maps[m].cameras(), maps[1 - m].cameras());
    let four = |v: &[Sighting; NUM_CAMERAS], c: [usize; 2]| -> Option<[f64; 4]> {
        let (a, b) = (v[c[0]]?, v[c[1]]?);
        Some([a[0], a[1], b[0], b[1]])
    };
    mids.iter()
        .enumerate()
        .map(|(i, q)| {
            if i + 1 == mids.len() {
                return four(goal, other);
            }
            ctx.database
                .iter()
                .find(|v| four(&v.image, cams) == Some(*q))
                .and_then(|v| four(&v.image, other))
        })
        .collect()
}

/// Whether `q` lies in camera `c`'s obstacle region grown by the margin.
fn in_margin(ctx: &RouteContext, c: usize, q: [f64; 2]) -> bool {
    let m = &ctx.masks(c).1;
    let (x, y) = (q[0].max(0.0) as usize, q[1].max(0.0) as usize);
    x >= m.width() || y >= m.height() || m.get(x, y)
}

/// The camera of map `cams` to plan a one-map route in: the front camera
/// `front`, unless an end lies within the obstacle's margin there and the
/// map's other camera sees both ends clear of its margin. Near the
/// obstacle's outline the margin is cleared around the ends (so they can be
/// planned from and to); two ends there leave the path unguarded, and a
/// path that moves mostly along that camera's line of sight, beside the
/// obstacle, can bring a link into it. The other camera then sees the
/// motion, and the obstacle's margin, as they are.
fn plan_camera_of(
    ctx: &RouteContext,
    cams: [usize; 2],
    front: usize,
    s: &[Sighting; NUM_CAMERAS],
    g: &[Sighting; NUM_CAMERAS],
) -> usize {
    let other = if cams[0] == front { cams[1] } else { cams[0] };
    let near = |c: usize| {
        [s[c], g[c]]
            .iter()
            .any(|q| q.is_none_or(|q| in_margin(ctx, c, q)))
    };
    if near(front) && !near(other) {
        other
    } else {
        front
    }
}

/// Plans a collision-free route from the end effector's sightings `s` to
/// the goal's `g`. One map when a front camera sees both ends (planned in
/// `plan_camera` if given, else in that front camera); otherwise two maps
/// that hand over at a middle point M, chosen from the examples that all
/// three cameras see clear of the obstacle.
pub fn plan_route(
    ctx: &RouteContext,
    p: &RouteParams,
    maps: &[Map; 2],
    s: &[Sighting; NUM_CAMERAS],
    g: &[Sighting; NUM_CAMERAS],
    plan_camera: Option<usize>,
) -> Result<Route, RouteError> {
    let front_map = |c: usize| {
        map_for_front(maps, c).ok_or_else(|| {
            RouteError::new(Failure::Failed, format!("no map reads camera {}", c + 1))
        })
    };
    // The top camera, which both maps read, may not see an end whole (a
    // link above it): its view is completed from the two front cameras'
    // through the database when both see it whole.
    let (s_done, g_done);
    let s = if s[TOP].is_none() {
        s_done = ctx.complete_top(s).ok_or_else(|| {
            RouteError::new(
                Failure::EndEffectorUnseen,
                "the top camera, which both maps read, does not see the end effector whole, \
                 and the front cameras do not both see it whole (to complete its view)",
            )
        })?;
        &s_done
    } else {
        s
    };
    let g = if g[TOP].is_none() {
        g_done = ctx.complete_top(g).ok_or_else(|| {
            RouteError::new(
                Failure::GoalUnseen,
                "the top camera, which both maps read, does not see the goal whole, \
                 and the front cameras do not both see it whole (to complete its view)",
            )
        })?;
        &g_done
    } else {
        g
    };
    // One map, through each front camera that sees both ends in turn: one
    // camera's image can have an end inside the obstacle's region (in
    // front of it, as that camera sees it) where the other's has not.
    let mut first_error = None;
    for c in [0usize, 1]
        .into_iter()
        .filter(|&c| s[c].is_some() && g[c].is_some())
    {
        let m = front_map(c)?;
        let cam = match plan_camera {
            Some(pc) if maps[m].cameras().contains(&pc) => pc,
            _ => plan_camera_of(ctx, maps[m].cameras(), c, s, g),
        };
        match plan_leg(ctx, p, maps, m, cam, s, g) {
            Ok(leg) => {
                return Ok(Route {
                    legs: vec![leg],
                    middle: None,
                })
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    let cs = [0usize, 1]
        .into_iter()
        .find(|&c| s[c].is_some())
        .ok_or_else(|| {
            RouteError::new(
                Failure::EndEffectorUnseen,
                "no front camera sees the end effector whole",
            )
        })?;
    let cg = [0usize, 1]
        .into_iter()
        .find(|&c| g[c].is_some())
        .ok_or_else(|| {
            RouteError::new(Failure::GoalUnseen, "no front camera sees the goal whole")
        })?;
    debug_assert_ne!(
        cs, cg,
        "a front camera that saw both would have planned one map"
    );
    // M must lie clear of the obstacle's (inflated) region in both front
    // cameras, where the two segments are planned.
    let clear = |c: usize, q: Option<[f64; 2]>| {
        q.is_some_and(|q| {
            let m = &ctx.masks(c).1;
            let (x, y) = (q[0] as usize, q[1] as usize);
            x < m.width() && y < m.height() && !m.get(x, y)
        })
    };
    let usable: Vec<TargetView> = ctx
        .database
        .iter()
        .filter(|v| clear(cs, v.image[cs]) && clear(cg, v.image[cg]))
        .copied()
        .collect();
    let mid = choose_middle(&usable, s, cs, g, cg, TOP).ok_or_else(|| {
        let e = "no example is seen by all three cameras clear of the obstacle, for a changeover";
        RouteError::new(Failure::NoRoute, e)
    })?;
    let (ms, mg) = (front_map(cs)?, front_map(cg)?);
    let first = plan_leg(ctx, p, maps, ms, cs, s, &mid.image)?;
    let second = plan_leg(ctx, p, maps, mg, cg, &mid.image, g)?;
    Ok(Route {
        legs: vec![first, second],
        middle: Some(mid.image),
    })
}

/// Farther than this from where the end effector is, in every camera, an
/// example is as good a place to step aside to as any, px.
const ASIDE_PX: f64 = 150.0;

/// A route that takes the end effector out of the way of a goal that no
/// map sees whole (the arm between it and a camera): to the example target
/// that lies farthest from the end effector (up to [`ASIDE_PX`]) in the
/// cameras that do not see the goal at all (in every camera if each sees
/// some of it), seen whole by all three cameras clear of the obstacle's
/// region, and among those nearest the goal where a camera sees it. The
/// arm swings its links out of the cameras' lines of sight to the goal;
/// the caller looks again from there.
pub fn plan_aside(
    ctx: &RouteContext,
    p: &RouteParams,
    maps: &[Map; 2],
    s: &[Sighting; NUM_CAMERAS],
    g: &[Sighting; NUM_CAMERAS],
) -> Result<Route, RouteError> {
    let clear = |c: usize, q: [f64; 2]| {
        let m = &ctx.masks(c).1;
        let (x, y) = (q[0] as usize, q[1] as usize);
        x < m.width() && y < m.height() && !m.get(x, y)
    };
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut ranked: Vec<(f64, f64, usize)> = ctx
        .database
        .iter()
        .enumerate()
        .filter_map(|(i, v)| {
            let im: [[f64; 2]; NUM_CAMERAS] = [v.image[0]?, v.image[1]?, v.image[2]?];
            if !(0..NUM_CAMERAS).all(|c| clear(c, im[c])) {
                return None;
            }
            // Away from where the end effector is in the cameras that do
            // not see the goal at all (the arm's silhouette hides it
            // there), or in every camera if each sees some of it.
            let hidden = (0..NUM_CAMERAS).filter(|&c| g[c].is_none());
            let cams: Vec<usize> = if g.iter().any(Option::is_none) {
                hidden.collect()
            } else {
                (0..NUM_CAMERAS).collect()
            };
            let away = cams
                .iter()
                .filter_map(|&c| s[c].map(|e| d(im[c], e)))
                .fold(f64::INFINITY, f64::min)
                .min(ASIDE_PX);
            // Where a camera sees the goal, away from it too, by half as
            // much: an example right above or below the goal would leave
            // the links in the front cameras' lines of sight to it.
            let off_goal = (0..NUM_CAMERAS)
                .filter(|c| !cams.contains(c))
                .filter_map(|c| g[c].map(|q| d(im[c], q)))
                .fold(f64::INFINITY, f64::min)
                .min(0.5 * ASIDE_PX);
            let near: f64 = (0..NUM_CAMERAS)
                .filter_map(|c| g[c].map(|q| d(im[c], q)))
                .sum();
            Some((away.min(2.0 * off_goal), near, i))
        })
        .collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
    let mut first_error = None;
    for &(_, _, i) in ranked.iter().take(4) {
        match plan_route(ctx, p, maps, s, &ctx.database[i].image, None) {
            Ok(r) => return Ok(r),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error
        .unwrap_or_else(|| RouteError::new(Failure::NoRoute, "no example target to step aside to")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 512² region per camera with a 60×60 px box at (200, 200).
    fn context() -> RouteContext {
        let raw = [0, 1, 2].map(|_| {
            let mut m = Mask::new(512, 512);
            for y in 200..260 {
                for x in 200..260 {
                    m.set(x, y, true);
                }
            }
            m
        });
        RouteContext::new(raw, [[0, 2], [1, 2]], &[], 8.0)
    }

    #[test]
    fn a_route_whose_ends_are_both_beside_the_obstacle_in_the_front_camera_is_planned_in_the_top_camera(
    ) {
        let ctx = context();
        let clear = Some([100.0, 100.0]);
        let beside = Some([264.0, 230.0]); // 4 px from the box: in the margin
        let far = Some([400.0, 400.0]);
        // Camera 1 sees the start beside the box, the top camera sees both
        // ends clear of it: the top camera plans.
        let s = [beside, None, clear];
        let g = [clear, None, far];
        assert_eq!(plan_camera_of(&ctx, [0, 2], 0, &s, &g), 2);
        // Both ends clear in camera 1: camera 1 plans, as the paper does.
        let s = [clear, None, beside];
        let g = [far, None, clear];
        assert_eq!(plan_camera_of(&ctx, [0, 2], 0, &s, &g), 0);
        // Beside the box in both cameras: camera 1 still plans first.
        let s = [beside, None, beside];
        assert_eq!(plan_camera_of(&ctx, [0, 2], 0, &s, &g), 0);
    }
}
