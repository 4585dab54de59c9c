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

#[test]
fn the_servo_tick_does_not_allocate() {
    let cfg = cfg();
    let mut hw = servo_sim::Hardware::new(&cfg.world(), &cfg.group, &[0.1, 0.8, 1.2, 0.5]);
    let mut cmd = JointCommand::zeroed(vm_msgs::RunId(1));
    cmd.n_joints = 4;
    cmd.joint_rad[..4].copy_from_slice(&[0.2, 0.9, 1.1, 0.6]);
    cmd.header = vm_msgs::Header::new(vm_msgs::RunId(1), Sender::Controller, 1, 1);
    hw.tick(Some(&cmd), true, 1);
    let n = count(|| {
        for k in 0..2000 {
            std::hint::black_box(hw.tick(Some(&cmd), true, k));
            std::hint::black_box(hw.tick(None, true, k));
        }
    });
    assert_eq!(n, 0, "servo tick allocated {n} times");
}

#[test]
fn camera_rendering_and_tracking_do_not_allocate() {
    let cfg = cfg();
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let params = tracker::TrackParams {
        search_radius_px: cfg.group.tracker_search_radius_px,
        partial_ratio: cfg.group.tracker_partial_ratio,
    };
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
        let goal = Some(Vec3::new(0.45, 0.05, 0.15));
        let mut step = |i: usize| {
            let th = [0.3 + 1e-3 * i as f64, 0.9, 1.2, 0.6];
            let f = &mut frames[i % 2];
            let d = dirty.get(f.as_ptr() as usize);
            r.render_reusing(&th, goal, f, d);
            std::hint::black_box(t.find(f));
        };
        step(0);
        step(1);
        let n = count(|| (2..1000).for_each(&mut step));
        assert_eq!(n, 0, "camera {} render + track allocated {n} times", k + 1);
    }
}

#[test]
fn the_controller_step_does_not_allocate_while_following() {
    let cfg = cfg();
    let (file, _) = visuomotor::train::train(&cfg, 1, 3000, 1, |_| {}).unwrap();
    let cell = visuomotor::setup::build_cell(&cfg);
    let (sc, start) = control::scenario(&cfg, &file, "one-map");
    let n = cfg.arm.joints.len();
    let (mut ctl, planner) = control::controller(&cfg, &file, control::careful(&cfg));
    let mut theta = [0.0; MAX_JOINTS];
    theta[..n].copy_from_slice(&start[..n]);
    let goal = cell.see_point(sc.goal_m);
    let sensed = |theta: &[f64; MAX_JOINTS]| Sensed {
        end_effector: cell.see_point(cell.arm().end_effector(&theta[..n])),
        target: goal,
        joint_rad: *theta,
        fresh: [true; 3],
    };
    for _ in 0..50 {
        let s = sensed(&theta);
        let step = ctl.step(&s);
        if let Some(request) = step.request {
            planner
                .jobs
                .send(PlanJob::Plan {
                    request,
                    frames: None,
                })
                .unwrap();
            let done = planner.done.recv().unwrap();
            ctl.on_route(done.id, done.result.map_err(|_| ()));
        }
        theta = step.joint_rad;
    }
    // Steady state: ramping, settling, feedback corrections, mid-targets.
    let mut sim = theta;
    let mut modes = [0usize; 6];
    let n_alloc = count(|| {
        for _ in 0..3000 {
            // The simulated cell (it allocates nothing either) stands in
            // for the observation.
            let s = sensed(&sim);
            let step = ctl.step(&s);
            assert!(step.request.is_none());
            modes[step.mode as usize] += 1;
            sim = step.joint_rad;
        }
    });
    assert!(
        modes[vm_control::Mode::Following as usize] > 1000,
        "{modes:?}"
    );
    assert_eq!(n_alloc, 0, "the controller step allocated {n_alloc} times");
}
