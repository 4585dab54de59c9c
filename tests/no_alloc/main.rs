//! Every stage's cycle step makes no heap allocation in steady state,
//! checked with a counting global allocator (per thread, so that other
//! threads of the test harness do not count).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use vm_cell::MAX_JOINTS;
use vm_control::{PlanJob, Sensed};
use vm_msgs::{JointCommand, Sender, FRAME_PIXELS};
use vm_world::{Arm, Camera, Scene, Vec3};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded as is.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[path = "../common/control.rs"]
mod control;

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

/// Allocations made by `f`.
fn count(f: impl FnOnce()) -> u64 {
    let before = allocations();
    f();
    allocations() - before
}

fn cfg() -> vm_sim::Config {
    vm_sim::Config::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ))
    .unwrap()
}

/// The default config's seed-1 maps (15,000 targets), trained once for the
/// binary.
fn maps() -> &'static vm_mapfile::MapFile {
    static FILE: std::sync::OnceLock<vm_mapfile::MapFile> = std::sync::OnceLock::new();
    FILE.get_or_init(|| {
        let cfg = cfg();
        visuomotor::train::train(&cfg, 1, cfg.training.targets, 1, |_| {})
            .unwrap()
            .0
    })
}

fn command(theta: &[f64]) -> JointCommand {
    let mut cmd = JointCommand::zeroed(vm_msgs::RunId(1));
    cmd.n_joints = theta.len() as u32;
    cmd.joint_rad[..theta.len()].copy_from_slice(theta);
    cmd.header = vm_msgs::Header::new(vm_msgs::RunId(1), Sender::Controller, 1, 1);
    cmd
}

#[test]
fn the_servo_tick_does_not_allocate_in_any_branch() {
    let cfg = cfg();
    let cell = visuomotor::setup::build_cell(&cfg);
    // A pose with a link inside the pillar: parry's contact query on a
    // penetrating shape is the branch most likely to allocate.
    let inside = {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let lim = cfg.arm.joints.clone();
        (0..200_000)
            .map(|_| {
                let th: Vec<f64> = lim
                    .iter()
                    .map(|j| rng.random_range(j.limits_rad[0]..j.limits_rad[1]))
                    .collect();
                th
            })
            .find(|th| cell.min_clearance_m(th) < -0.01)
            .expect("a pose 1 cm inside an obstacle")
    };
    let mut hw = servo_sim::Hardware::new(&cfg.world(), &cfg.group, &inside);
    let into = command(&inside);
    let free = command(&[0.2, 0.9, 1.1, 0.6]);
    let mut beyond = free;
    beyond.joint_rad[1] = cfg.arm.joints[1].limits_rad[1] + 0.5; // refused
    let mut nan = free;
    nan.joint_rad[2] = f64::NAN; // malformed
    let mut wrong = free;
    wrong.n_joints = 3; // another arm's
    hw.tick(Some(&into), true, 1);
    let mut collided = 0;
    let n = count(|| {
        for k in 0..500 {
            // Held in the obstacle, then moving out and back in.
            collided += hw.tick(Some(&into), true, k).collision as usize;
            std::hint::black_box(hw.tick(Some(&free), true, k));
            std::hint::black_box(hw.tick(None, true, k)); // a missed command
            std::hint::black_box(hw.tick(Some(&beyond), true, k));
            std::hint::black_box(hw.tick(Some(&nan), true, k));
            std::hint::black_box(hw.tick(Some(&wrong), true, k));
            std::hint::black_box(hw.tick(None, false, k)); // before the loop
        }
        hw.set_clamp(true);
        for k in 0..500 {
            std::hint::black_box(hw.tick(Some(&beyond), true, k)); // clamped
            std::hint::black_box(hw.tick(Some(&into), true, k));
        }
    });
    assert!(collided > 0, "the penetrating branch never ran");
    let refused = hw.tick(Some(&nan), true, 0).rejected_commands;
    assert!(refused >= 1500, "only {refused} commands refused");
    assert_eq!(n, 0, "servo tick allocated {n} times");
}

#[test]
fn camera_rendering_and_tracking_do_not_allocate_and_find_lost_markers() {
    let cfg = cfg();
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let params = tracker::TrackParams {
        search_radius_px: cfg.group.tracker_search_radius_px,
        partial_ratio: cfg.group.tracker_partial_ratio,
    };
    // The goal jumps every 100 frames (out of the tracker's window) and is
    // gone for 20 frames before each jump: the lost-marker search runs.
    let goals = [
        Vec3::new(0.45, 0.05, 0.15),
        Vec3::new(0.38, -0.12, 0.10),
        Vec3::new(0.50, 0.12, 0.20),
    ];
    for k in 0..3 {
        let r = vm_render::Renderer::new(
            Camera::new(cfg.cameras[k].clone()),
            arm.clone(),
            &scene,
            cfg.group.marker_radius_m,
        );
        let mut frames = [vec![0u8; FRAME_PIXELS], vec![0u8; FRAME_PIXELS]];
        let mut dirty = vm_render::DirtyTable::new(4);
        let mut t = tracker::MarkerTracker::new(params);
        // (frames the target was seen whole, of those the renderer showed
        // whole; frames until found again after each jump, worst)
        let (mut found, mut shown, mut refind, mut lost_since) = (0, 0, 0usize, None);
        let mut step = |i: usize| {
            let th = [0.3 + 1e-3 * i as f64, 0.9, 1.2, 0.6];
            let goal = (i % 100 < 80).then(|| goals[(i / 100) % 3]);
            let f = &mut frames[i % 2];
            let d = dirty.get(f.as_ptr() as usize);
            let truth = r.render_reusing(&th, goal, f, d);
            let [ee, tg] = t.find(f);
            std::hint::black_box(ee);
            if truth.target_whole == 1 {
                shown += 1;
                match (tg.whole(), lost_since) {
                    (Some(_), Some(s)) => {
                        refind = refind.max(i - s);
                        lost_since = None;
                        found += 1;
                    }
                    (Some(_), None) => found += 1,
                    (None, None) => lost_since = Some(i),
                    (None, Some(_)) => {}
                }
            }
        };
        step(0);
        step(1);
        let n = count(|| (2..1000).for_each(&mut step));
        assert_eq!(n, 0, "camera {} render + track allocated {n} times", k + 1);
        assert!(
            shown > 300,
            "camera {}: the target was shown whole in {shown} frames",
            k + 1
        );
        assert!(
            found * 10 >= shown * 9,
            "camera {}: the target found in {found} of {shown} frames",
            k + 1
        );
        // One stripe of the frame a cycle, eight stripes: found within 10.
        assert!(
            refind <= 10,
            "camera {}: found again only after {refind} frames",
            k + 1
        );
    }
}

/// The controller stepped through the simulated cell (true sightings), the
/// arm following its command exactly; allocations on this thread counted.
struct Drive {
    cell: vm_world::SimCell,
    ctl: vm_control::Controller,
    planner: vm_control::PlannerThread,
    theta: [f64; MAX_JOINTS],
    n: usize,
    goal: Vec3,
    modes: [usize; 6],
    maps_used: Vec<u32>,
}

impl Drive {
    fn new(scenario: &str) -> Self {
        let cfg = cfg();
        let file = maps();
        let (sc, start) = control::scenario(&cfg, file, scenario);
        let (ctl, planner) = control::controller(&cfg, file, control::careful(&cfg));
        Self {
            cell: visuomotor::setup::build_cell(&cfg),
            ctl,
            planner,
            theta: start,
            n: cfg.arm.joints.len(),
            goal: sc.goal_m,
            modes: [0; 6],
            maps_used: Vec::with_capacity(64),
        }
    }

    /// `cycles` cycles with the cameras in `stale` delivering nothing;
    /// routes planned on the planner thread (its allocations are its own).
    fn run(&mut self, cycles: usize, stale: [bool; 3]) {
        for _ in 0..cycles {
            let mut s = Sensed {
                end_effector: self
                    .cell
                    .see_point(self.cell.arm().end_effector(&self.theta[..self.n])),
                target: self.cell.see_point(self.goal),
                joint_rad: self.theta,
                fresh: stale.map(|s| !s),
            };
            for c in 0..3 {
                if stale[c] {
                    s.end_effector[c] = None;
                    s.target[c] = None;
                }
            }
            let step = self.ctl.step(&s);
            if let Some(request) = step.request {
                let job = PlanJob::Plan {
                    request,
                    frames: None,
                };
                self.planner.jobs.send(job).unwrap();
                // Polled, as the stage does: a blocking receive sets up the
                // channel's per-thread waiting context once (an allocation
                // of the test, not of the controller).
                let done = loop {
                    match self.planner.done.try_recv() {
                        Ok(d) => break d,
                        Err(_) => std::thread::yield_now(),
                    }
                };
                let old = self.ctl.on_route(done.id, done.result.map_err(|_| ()));
                // The stage hands the old route back to the planner thread
                // to drop; here it is only forgotten.
                std::mem::forget(old);
            }
            self.modes[step.mode as usize] += 1;
            if step.map != 0 && self.maps_used.last() != Some(&step.map) {
                self.maps_used.push(step.map);
            }
            self.theta = step.joint_rad;
        }
    }
}

const FRESH: [bool; 3] = [false; 3];

#[test]
fn the_controller_step_does_not_allocate_on_the_two_map_route() {
    // Planning (the request and the route's hand-over), ramping, feedback,
    // mid-targets and the changeover at M.
    let mut d = Drive::new("two-map");
    let n = count(|| d.run(12_000, FRESH));
    use vm_control::Mode;
    assert!(
        d.modes[Mode::Reached as usize] > 0,
        "not reached: {:?}",
        d.ctl
    );
    assert_eq!(d.maps_used, [2, 1], "no changeover");
    assert_eq!(n, 0, "the controller step allocated {n} times");
}

#[test]
fn the_controller_step_does_not_allocate_holding_handing_over_and_back() {
    use vm_control::Mode;
    let mut d = Drive::new("one-map");
    d.run(300, FRESH); // planned, following with map 1
    assert_eq!(d.ctl.mode(), Mode::Following);
    let n = count(|| {
        d.run(100, [false, false, true]); // camera 3 stale: holding
        d.run(50, FRESH); // resumes
        d.run(300, [true, false, false]); // camera 1 stale: map 2 takes over
        d.run(20_000, FRESH); // map 1 takes the leg back, on to the goal
    });
    assert!(d.modes[Mode::Holding as usize] >= 100, "{:?}", d.modes);
    assert_eq!(d.ctl.map_switches(), 1, "no handover");
    assert_eq!(d.maps_used, [1, 2, 1], "no handover and hand-back");
    assert_eq!(d.ctl.mode(), Mode::Reached, "{:?}", d.ctl);
    assert_eq!(n, 0, "the controller step allocated {n} times");
}
