//! The stages of the process group without IPC: the tracker's step on
//! rendered frames, and the controller's step closing the loop through the
//! simulated cell.

use rand::{Rng, SeedableRng};

use vm_control::{Hold, Mode, PlanJob, Sensed};
use vm_msgs::FRAME_PIXELS;
use vm_world::{Arm, Camera, Scene, Servo, Vec3};

fn cfg() -> vm_sim::Config {
    vm_sim::Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .unwrap()
}

fn track_params(cfg: &vm_sim::Config) -> tracker::TrackParams {
    tracker::TrackParams {
        search_radius_px: cfg.group.tracker_search_radius_px,
        partial_ratio: cfg.group.tracker_partial_ratio,
    }
}

fn renderers(cfg: &vm_sim::Config) -> Vec<vm_render::Renderer> {
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    (0..3)
        .map(|k| {
            vm_render::Renderer::new(
                Camera::new(cfg.cameras[k].clone()),
                arm.clone(),
                &scene,
                cfg.group.marker_radius_m,
            )
        })
        .collect()
}

#[test]
fn tracker_centroids_are_subpixel_and_partial_markers_are_flagged() {
    let cfg = cfg();
    let params = track_params(&cfg);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut frame = vec![0u8; FRAME_PIXELS];
    let (mut sum, mut count, mut max) = (0.0, 0usize, 0.0f64);
    for (k, r) in renderers(&cfg).iter().enumerate() {
        let mut t = tracker::MarkerTracker::new(params);
        // A slow random walk, as the arm moves, through the workspace.
        let mut theta = [0.0, 0.8, 1.4, 0.5];
        for i in 0..400 {
            for v in theta.iter_mut() {
                *v += rng.random_range(-0.004..0.004);
            }
            let goal = Vec3::new(0.45 + 0.1 * (i as f64 * 0.01).sin(), 0.08, 0.16);
            let truth = r.render(&theta, Some(goal), &mut frame);
            let [ee, tg] = if i == 0 {
                t.find_full(&frame)
            } else {
                t.find(&frame)
            };
            for (s, uv, whole) in [
                (ee, truth.end_effector_uv_px, truth.end_effector_whole),
                (tg, truth.target_uv_px, truth.target_whole),
            ] {
                if whole == 1 && i > 10 {
                    let found = s.whole().unwrap_or_else(|| {
                        panic!(
                            "camera {}: a whole marker was missed at step {i}: {s:?}",
                            k + 1
                        )
                    });
                    let e = (found[0] - uv[0]).hypot(found[1] - uv[1]);
                    sum += e;
                    count += 1;
                    max = max.max(e);
                }
            }
        }
    }
    let mean = sum / count as f64;
    assert!(count > 1000, "{count} samples");
    assert!(mean <= 0.05, "mean centroid error {mean:.4} px");
    assert!(max <= 0.1, "largest centroid error {max:.4} px");

    // A target marker moved behind the pillar's edge in camera 1. Where
    // enough of its rim shows, the tracker gives its centre from the rim,
    // as accurately as a whole marker's; where too little shows, it flags
    // it partial.
    let r1 = &renderers(&cfg)[0];
    let (mut flagged, mut fitted, mut sum, mut max) = (0, 0, 0.0, 0.0f64);
    let away = [0.0, 0.2, 0.3, 0.2]; // the arm out of the way
    for i in 0..200 {
        let goal = Vec3::new(0.46, -0.10 + 0.001 * i as f64, 0.12);
        let truth = r1.render(&away, Some(goal), &mut frame);
        let mut t = tracker::MarkerTracker::new(params);
        let [_, tg] = t.find_full(&frame);
        if truth.target_whole == 0 && tg.seen == 1 {
            if tg.partial == 1 {
                flagged += 1;
            } else {
                let uv = truth.target_uv_px;
                let e = (tg.uv_px[0] - uv[0]).hypot(tg.uv_px[1] - uv[1]);
                (fitted, sum, max) = (fitted + 1, sum + e, max.max(e));
            }
        }
    }
    let mean = sum / fitted.max(1) as f64;
    eprintln!(
        "cut by the pillar: {fitted} measured (mean {mean:.4} px, max {max:.4} px), {flagged} flagged partial"
    );
    assert!(flagged > 0, "no partial marker was flagged");
    assert!(fitted >= 10, "only {fitted} cut markers were measured");
    assert!(
        mean <= 0.05 && max <= 0.1,
        "cut markers' centres: mean error {mean:.4} px, largest {max:.4} px over {fitted}"
    );
}

#[test]
fn the_controller_step_follows_the_two_map_route_without_collision() {
    let cfg = cfg();
    let file = vm_mapfile::MapFile::load(&crate::shared_map_file()).unwrap();
    let (sc, start) = crate::control::scenario(&cfg, &file, "two-map");
    let cell = visuomotor::setup::build_cell(&cfg);
    let n = cfg.arm.joints.len();
    let period_s = cfg.group.period_us as f64 * 1e-6;
    let cams = [file.maps[0].cameras(), file.maps[1].cameras()];
    let (mut ctl, planner) = crate::control::controller(&cfg, &file, cfg.control_params());
    let mut vmax = [0.0; vm_cell::MAX_JOINTS];
    vmax[..n].fill(cfg.group.servo_max_velocity_radps);
    let mut servo = Servo::new(cell.arm().clone(), vmax, 0.02, &start[..n]);
    let (mut collisions, mut min_clear) = (0, f64::INFINITY);
    let mut mode = Mode::Idle;
    let mut maps_used = Vec::new();
    for _cycle in 0..30_000 {
        let theta = servo.joint_rad().to_vec();
        let ee = cell.arm().end_effector(&theta);
        let mut joint_rad = [0.0; vm_cell::MAX_JOINTS];
        joint_rad[..n].copy_from_slice(&theta);
        let target = cell.see_point(sc.goal_m);
        let step = ctl.step(&Sensed {
            end_effector: cell.see_point(ee),
            target,
            joint_rad,
            fresh: [true; 3],
            target_any: target,
        });
        if let Some(request) = step.request {
            planner
                .jobs
                .send(PlanJob::Plan {
                    request,
                    frames: None,
                })
                .unwrap();
            let done = planner.done.recv().unwrap();
            assert!(
                done.result.is_ok(),
                "planning failed: {:?}",
                done.result.err()
            );
            ctl.on_route(done.id, done.result.map_err(|e| e.why));
        }
        if step.map != 0 && maps_used.last() != Some(&step.map) {
            maps_used.push(step.map);
        }
        servo.step(Some(&step.joint_rad[..n]), period_s);
        let c = cell.min_clearance_m(servo.joint_rad());
        min_clear = min_clear.min(c);
        collisions += usize::from(c <= 0.0);
        mode = step.mode;
        if mode == Mode::Reached {
            break;
        }
    }
    assert_eq!(mode, Mode::Reached, "the goal was not reached: {ctl:?}");
    assert_eq!(collisions, 0, "min clearance {min_clear}");
    assert_eq!(maps_used, vec![2, 1], "two-map goes from map 2 to map 1");
    let err = visuomotor::eval::true_error_px(&cell, servo.joint_rad(), sc.goal_m, cams[0]);
    assert!(err <= 0.5, "final error {err:.3} px");
    assert!(ctl.last_changeover_jump_rad().to_degrees() <= 2.0);
}

/// The one-map scenario, seen by the simulated cameras (true projections:
/// these tests are about the controller's decisions, not the tracker), and
/// a controller with its planner thread.
struct OneMap {
    cell: vm_world::SimCell,
    goal_m: Vec3,
    n: usize,
    file: vm_mapfile::MapFile,
    ctl: vm_control::Controller,
    planner: vm_control::PlannerThread,
    theta: [f64; vm_cell::MAX_JOINTS],
}

impl OneMap {
    fn new() -> Self {
        let cfg = cfg();
        let file = vm_mapfile::MapFile::load(&crate::shared_map_file()).unwrap();
        let (sc, start) = crate::control::scenario(&cfg, &file, "one-map");
        let cell = visuomotor::setup::build_cell(&cfg);
        let n = cfg.arm.joints.len();
        let (ctl, planner) = crate::control::controller(&cfg, &file, crate::control::careful(&cfg));
        let mut theta = [0.0; vm_cell::MAX_JOINTS];
        theta[..n].copy_from_slice(&start[..n]);
        Self {
            cell,
            goal_m: sc.goal_m,
            n,
            file,
            ctl,
            planner,
            theta,
        }
    }

    /// This cycle's sightings, with the end effector and the target hidden
    /// from the cameras (0-based) marked in `stale`.
    fn sense(&self, stale: [bool; 3]) -> Sensed {
        let mut ee = self
            .cell
            .see_point(self.cell.arm().end_effector(&self.theta[..self.n]));
        let mut target = self.cell.see_point(self.goal_m);
        for c in 0..3 {
            if stale[c] {
                ee[c] = None;
                target[c] = None;
            }
        }
        Sensed {
            end_effector: ee,
            target,
            joint_rad: self.theta,
            fresh: stale.map(|s| !s),
            target_any: target,
        }
    }

    /// The controller's settle time for a new goal, cycles.
    fn ctl_settle_cycles(&self) -> u32 {
        crate::control::careful(&cfg()).goal_settle_cycles
    }

    /// Plans a request on the planner thread and hands the route over.
    fn plan(&mut self, request: vm_control::RouteRequest) {
        self.planner
            .jobs
            .send(PlanJob::Plan {
                request,
                frames: None,
            })
            .unwrap();
        let done = self.planner.done.recv().unwrap();
        assert!(done.result.is_ok(), "{:?}", done.result.err());
        self.ctl.on_route(done.id, done.result.map_err(|e| e.why));
    }

    /// `cycles` cycles with `s`, planning when asked; the arm follows the
    /// command exactly.
    fn run(&mut self, cycles: usize, s: impl Fn(&Self) -> Sensed) {
        for _ in 0..cycles {
            let step = self.ctl.step(&s(self));
            if let Some(request) = step.request {
                self.plan(request);
            }
            self.theta = step.joint_rad;
        }
    }
}

const ALL: [bool; 3] = [false; 3];

#[test]
fn the_controller_holds_or_switches_maps_when_a_camera_dies() {
    let mut c = OneMap::new();
    // Plan and start moving.
    c.run(200, |c| c.sense(ALL));
    assert_eq!(c.ctl.mode(), Mode::Following);
    // Camera 3 goes stale: the command freezes at once.
    let held = c.ctl.step(&c.sense([false, false, true]));
    assert_eq!(held.mode, Mode::Holding);
    for _ in 0..100 {
        let s = c.ctl.step(&c.sense([false, false, true]));
        assert_eq!(s.joint_rad, held.joint_rad, "no motion from stale data");
        assert!(s.request.is_none(), "no replanning from stale data");
    }
    // It comes back: the controller resumes.
    let s = c.ctl.step(&c.sense(ALL));
    assert_eq!(s.mode, Mode::Following);
    assert_eq!(
        c.ctl.map_switches(),
        0,
        "map 2 needs camera 3 too: no switch"
    );

    // Camera 1 goes stale while camera 2 sees the arm and the goal: map 2
    // takes over in the first stale cycle.
    let hide_cam1 = [true, false, false];
    let s = c.sense(hide_cam1);
    let map2 = &c.file.maps[1];
    assert!(
        map2.input_from(&s.end_effector).is_some() && map2.input_from(&s.target).is_some(),
        "camera 2 sees the arm and the goal here"
    );
    let step = c.ctl.step(&s);
    assert_eq!(
        c.ctl.map_switches(),
        1,
        "map 2 takes over in the first stale cycle"
    );
    // The planned path's mid-targets are examples that camera 2 saw too,
    // and camera 2 saw the goal: map 2 takes the path over without
    // replanning.
    assert!(step.request.is_none(), "a replan instead of a handover");
    assert_eq!(step.mode, Mode::Following);
    assert_eq!(step.map, 2, "map 2 now commands");
    // And it goes on to the goal with map 2 alone.
    c.run(20_000, |c| c.sense(hide_cam1));
    assert_eq!(c.ctl.mode(), Mode::Reached, "{:?}", c.ctl);
    assert!(
        c.cell.min_clearance_m(&c.theta[..c.n]) > 0.0,
        "in collision at the goal"
    );
}

#[test]
fn a_goal_the_other_map_missed_at_planning_is_taken_from_a_later_cycle() {
    let mut c = OneMap::new();
    // While the route is planned, the target is hidden from camera 2 (as
    // by a link in front of it): the route has no goal in map 2's space.
    let mut s = c.sense(ALL);
    s.target[1] = None;
    let request = (0..=c.ctl_settle_cycles())
        .find_map(|_| c.ctl.step(&s).request)
        .expect("a goal in view asks for a route");
    c.plan(request);
    let alt_goal = |c: &OneMap| *c.ctl.route().unwrap().legs[0].alt_mids.last().unwrap();
    assert_eq!(c.ctl.route().unwrap().legs[0].map, 0, "map 1 plans one-map");
    assert!(alt_goal(&c).is_none(), "camera 2 did not see the goal");
    // A target seen 10 px away in every camera is a goal that has moved (a
    // new route follows once it holds still): not taken for this route.
    let mut moved = c.sense(ALL);
    for v in moved.target.iter_mut().flatten() {
        v[0] += 10.0;
    }
    c.ctl.step(&moved);
    assert!(alt_goal(&c).is_none(), "a moved goal was taken");
    // Camera 2 sees the planned goal: the next cycle fills it in.
    c.run(1, |c| c.sense(ALL));
    let g = alt_goal(&c).expect("the goal in map 2's space, from camera 2 and 3");
    let seen = c.file.maps[1].input_from(&c.sense(ALL).target).unwrap();
    assert_eq!(g, [seen[0], seen[1], seen[2], seen[3]]);
    // So when camera 1 dies, map 2 takes the path over at once.
    c.run(200, |c| c.sense(ALL));
    let step = c.ctl.step(&c.sense([true, false, false]));
    assert!(step.request.is_none(), "a replan instead of a handover");
    assert_eq!((step.mode, step.map), (Mode::Following, 2));
    assert_eq!(c.ctl.map_switches(), 1);
    // Camera 1 is back (it had dropped one frame): map 1, which planned the
    // leg, takes it back once it has seen the end effector for 50 cycles
    // in a row (a marker flickering on a silhouette's edge must not hand
    // the leg back and forth every cycle).
    for k in 0..50 {
        let step = c.ctl.step(&c.sense(ALL));
        assert_eq!((step.mode, step.map), (Mode::Following, 2), "cycle {k}");
    }
    let step = c.ctl.step(&c.sense(ALL));
    assert_eq!((step.mode, step.map), (Mode::Following, 1));
    assert_eq!(c.ctl.map_switches(), 1, "a hand-back is not a switch");
    // And the route goes on to the goal.
    c.run(20_000, |c| c.sense(ALL));
    assert_eq!(c.ctl.mode(), Mode::Reached, "{:?}", c.ctl);
}

#[test]
fn a_new_goal_is_planned_for_once_its_view_holds_still() {
    let mut c = OneMap::new();
    let settle = c.ctl_settle_cycles();
    assert!(settle > 1);
    // The goal's first cycles: camera 1 has not found the target yet (or
    // missed its deadline), so camera 2 is the front camera that sees both
    // ends. Planned now, map 2 would drive. The request waits.
    let mut early = c.sense(ALL);
    early.target[0] = None;
    for k in 0..4 {
        let step = c.ctl.step(&early);
        assert!(step.request.is_none(), "cycle {k}: planned too early");
    }
    // Then the view holds still: planned after the settle time, from the
    // full view, with map 1.
    let full = c.sense(ALL);
    let mut asked = None;
    for k in 0..=settle {
        let step = c.ctl.step(&full);
        if let Some(r) = step.request {
            asked = Some((k, r));
            break;
        }
    }
    let (k, request) = asked.expect("planned once the view held still");
    assert_eq!(k, settle, "asked after exactly the settle time");
    assert_eq!(request.to, full.target);
    c.plan(request);
    assert_eq!(c.ctl.route().unwrap().legs[0].map, 0, "map 1 plans one-map");

    // Only cycles in which every camera delivered count: camera 2 misses
    // every other frame (its tracker cannot search then) and has not found
    // the target yet; it sees nothing either way, but the settle time runs
    // at half speed.
    let mut c = OneMap::new();
    let first = (0..4 * settle)
        .find(|&i| {
            let mut s = c.sense([false, i % 2 == 0, false]);
            s.target[1] = None;
            c.ctl.step(&s).request.is_some()
        })
        .expect("planned once enough full cycles had passed");
    assert_eq!(first, 2 * settle - 1, "counted only the full cycles");

    // A camera that is down sees nothing, steadily: after the settle time
    // it is taken as down, and the goal is planned without it one settle
    // time later.
    let mut c = OneMap::new();
    let down = c.sense([false, true, false]);
    let first = (0..4 * settle)
        .find(|_| c.ctl.step(&down).request.is_some())
        .expect("planned without the camera that is down");
    assert_eq!(first, 2 * settle - 1);
}

#[test]
fn every_hold_says_why_and_a_goal_no_map_sees_is_stepped_aside_from() {
    let mut c = OneMap::new();
    // No camera sees a target: idle, and says so.
    let mut none = c.sense(ALL);
    none.target = [None; 3];
    none.target_any = [None; 3];
    let step = c.ctl.step(&none);
    assert_eq!((step.mode, step.hold), (Mode::Idle, Hold::NoGoal));
    // Only camera 1 sees the goal (as if links hid it from the others): no
    // map sees it, and one camera cannot complete the view. The controller
    // asks for routes out of its way, twice, then holds, saying why; no
    // pose on the way collides.
    let hidden = |c: &OneMap| {
        let mut s = c.sense(ALL);
        for k in [1, 2] {
            s.target[k] = None;
            s.target_any[k] = None;
        }
        s
    };
    let mut asides = 0;
    let mut min_clear = f64::INFINITY;
    for _ in 0..30_000 {
        let step = c.ctl.step(&hidden(&c));
        if let Some(r) = step.request {
            assert!(r.aside, "a route to a goal no map sees");
            asides += 1;
            c.plan(r);
        }
        c.theta = step.joint_rad;
        min_clear = min_clear.min(c.cell.min_clearance_m(&c.theta[..c.n]));
        if asides == 2 && (step.mode, step.hold) == (Mode::Holding, Hold::GoalUnseen) {
            break;
        }
    }
    assert_eq!(asides, 2, "{:?}", c.ctl);
    assert_eq!(c.ctl.hold(), Hold::GoalUnseen);
    assert!(
        min_clear > 0.0,
        "a pose collided stepping aside: {min_clear} m"
    );
    // The top camera sees it again: a route to it, and the goal reached.
    c.run(20_000, |c| c.sense(ALL));
    assert_eq!(c.ctl.mode(), Mode::Reached, "{:?}", c.ctl);
}

#[test]
fn a_marker_found_by_a_sliver_of_a_search_stripe_is_measured_whole_soon_after() {
    // A target lost for a while is searched a set of rows a cycle (one in
    // 16; before, a stripe of 64 rows). It can be found first by a few of
    // its rows, at its edge; the window it is then measured in must grow
    // to the whole disc, not keep the sliver's size (which left a goal
    // unseen in camera 2 for 2 s on the five-joint cell, with stripes).
    let cfg = cfg();
    let params = track_params(&cfg);
    let (c, r) = ([325.65, 328.75], 10.1); // rows 318.65..338.85; a boundary at 320
    let mut disc = vec![0u8; FRAME_PIXELS];
    for y in 300..360 {
        for x in 300..350 {
            let d = (x as f64 + 0.5 - c[0]).hypot(y as f64 + 0.5 - c[1]);
            let cover = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
            if let Some(code) = vm_msgs::pixel::marker(vm_msgs::pixel::TARGET_BASE, cover) {
                disc[y * 512 + x] = code;
            }
        }
    }
    let empty = vec![0u8; FRAME_PIXELS];
    // Every phase of the stripe search when the target appears.
    for lost in 3..11 {
        let mut t = tracker::MarkerTracker::new(params);
        for _ in 0..lost {
            t.find(&empty);
        }
        let seen = (0..20).find_map(|k| {
            let [_, tg] = t.find(&disc);
            tg.whole().map(|uv| (k, uv))
        });
        let (k, uv) = seen.unwrap_or_else(|| panic!("lost {lost} cycles: never measured whole"));
        assert!(k <= 10, "lost {lost} cycles: whole after {k} cycles");
        assert!((uv[0] - c[0]).hypot(uv[1] - c[1]) < 0.05, "{uv:?}");
    }
}

#[test]
fn a_goal_the_top_camera_does_not_see_is_completed_from_the_front_cameras_and_reached() {
    // A link hides the goal from the top camera, which both maps read; both
    // front cameras see it whole. The planner completes the top camera's
    // view through the example database, and the goal is planned at once
    // (no step aside) and reached, within the reach tolerance of where the
    // top camera really sees it.
    let mut c = OneMap::new();
    let top_hidden = |c: &OneMap| {
        let mut s = c.sense(ALL);
        s.target[2] = None;
        s.target_any[2] = None;
        s
    };
    let full = c.sense(ALL);
    assert!(
        full.target.iter().all(Option::is_some),
        "every camera sees the goal"
    );
    let mut planned = 0;
    for _ in 0..20_000 {
        let step = c.ctl.step(&top_hidden(&c));
        if let Some(r) = step.request {
            assert!(!r.aside, "planned for, not stepped aside from");
            planned += 1;
            c.plan(r);
        }
        c.theta = step.joint_rad;
        if step.mode == Mode::Reached {
            break;
        }
    }
    assert_eq!(planned, 1);
    assert_eq!(c.ctl.mode(), Mode::Reached, "{:?}", c.ctl);
    let seen = c.sense(ALL);
    let (e, g) = (seen.end_effector[2].unwrap(), full.target[2].unwrap());
    let err = (e[0] - g[0]).hypot(e[1] - g[1]);
    let tol = cfg().planner.reach_tolerance_px;
    assert!(
        err <= tol + 0.35,
        "{err:.3} px from the goal in the top camera"
    );
}

#[test]
fn a_target_the_end_effector_partly_covers_is_found_whole_at_its_centre() {
    // The end-effector marker is drawn over the target: where the two
    // overlap, the tracker finds the target's centre from the rim that
    // still shows (or fits its disc around the lens the other marker
    // hides), instead of flagging it partial.
    let cfg = cfg();
    let params = track_params(&cfg);
    let arm = Arm::new(cfg.arm.clone());
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    let mut frame = vec![0u8; FRAME_PIXELS];
    let (mut hidden, mut fitted, mut sum, mut max) = (0, 0, 0.0, 0.0f64);
    for r in renderers(&cfg).iter() {
        for _ in 0..300 {
            let theta = [
                rng.random_range(-0.3..0.3),
                rng.random_range(0.6..1.0),
                rng.random_range(1.2..1.6),
                rng.random_range(0.3..0.7),
            ];
            let ee = arm.end_effector(&theta);
            let off = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize()
                * rng.random_range(0.008..0.02);
            let truth = r.render(&theta, Some(ee + off), &mut frame);
            let [e, tg] = tracker::MarkerTracker::new(params).find_full(&frame);
            if truth.target_whole == 1 || tg.seen == 0 || e.whole().is_none() {
                continue;
            }
            hidden += 1;
            if let Some(uv) = tg.whole() {
                fitted += 1;
                let err = (uv[0] - truth.target_uv_px[0]).hypot(uv[1] - truth.target_uv_px[1]);
                sum += err;
                max = max.max(err);
            }
        }
    }
    let mean = sum / fitted.max(1) as f64;
    eprintln!(
        "{fitted} of {hidden} partly covered targets fitted: mean {mean:.3} px, max {max:.3} px"
    );
    assert!(hidden >= 100, "{hidden} covered targets");
    // Measured: 815 of 866, mean 0.002 px, largest 0.005 px (the lens
    // fit alone: about half of them, mean 0.054 px).
    assert!(fitted * 10 >= hidden * 8, "{fitted} of {hidden} fitted");
    assert!(
        mean <= 0.02 && max <= 0.05,
        "mean {mean:.3} px, max {max:.3} px"
    );
}

/// The servo's clearance (exact for the nearest link only) gives the same
/// smallest clearance, bit for bit, and the same collisions as the exact
/// one on random poses of cells with one and two obstacles, and never a
/// link value above its exact clearance.
#[test]
fn bounded_link_clearances_keep_the_minimum_exact() {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    let (mut colliding, mut skipped) = (0, 0);
    for cell in [
        "default.toml",
        "cells/two-obstacles.toml",
        "cells/five-joint.toml",
    ] {
        let cfg = vm_sim::Config::load(format!("{}/../config/{cell}", env!("CARGO_MANIFEST_DIR")))
            .unwrap();
        let sim = vm_world::SimCell::new(
            Arm::new(cfg.arm.clone()),
            cfg.cameras.clone().map(Camera::new),
            Scene::new(cfg.obstacles.clone()),
        );
        let n = cfg.arm.joints.len();
        for _ in 0..3000 {
            let th: Vec<f64> = cfg
                .arm
                .joints
                .iter()
                .map(|j| rng.random_range(j.limits_rad[0]..=j.limits_rad[1]))
                .collect();
            let (mut exact, mut bounded) = ([f64::INFINITY; 8], [f64::INFINITY; 8]);
            sim.link_clearances(&th, &mut exact);
            sim.link_clearances_bounded(&th, &mut bounded);
            let min = |c: &[f64]| c.iter().copied().fold(f64::INFINITY, f64::min);
            assert_eq!(
                min(&exact[..n]).to_bits(),
                min(&bounded[..n]).to_bits(),
                "{cell} {th:?}"
            );
            let hit = |c: &[f64]| c.iter().any(|&c| c <= 0.0);
            assert_eq!(hit(&exact[..n]), hit(&bounded[..n]), "{cell} {th:?}");
            for i in 0..n {
                assert!(
                    bounded[i] <= exact[i],
                    "{cell} link {i}: {} above {}",
                    bounded[i],
                    exact[i]
                );
                skipped += usize::from(bounded[i] != exact[i]);
            }
            colliding += usize::from(hit(&exact[..n]));
        }
    }
    assert!(
        colliding >= 10 && skipped > 5000,
        "{colliding} colliding poses, {skipped} link queries skipped"
    );
}
