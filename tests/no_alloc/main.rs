//! Every stage's cycle step makes no heap allocation in steady state,
//! checked with a counting global allocator (per thread, so that other
//! threads of the test harness do not count).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

use vm_cell::MAX_JOINTS;
use vm_control::{PlanJob, Sensed};
use vm_msgs::{JointCommand, Sender, FRAME_PIXELS};
use vm_world::{Arm, Camera, Scene, Vec3};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    /// The size of this thread's last allocation.
    static LAST_SIZE: Cell<usize> = const { Cell::new(0) };
    /// The size of this thread's first allocation since it was reset.
    static FIRST_SIZE: Cell<usize> = const { Cell::new(0) };
    /// Allocations of these sizes are counted apart, in `OF_SIZE`.
    static APART: Cell<[usize; 2]> = const { Cell::new([usize::MAX; 2]) };
    static OF_SIZE: Cell<[u64; 2]> = const { Cell::new([0; 2]) };
}

fn note(layout: Layout) {
    LAST_SIZE.with(|c| c.set(layout.size()));
    FIRST_SIZE.with(|c| {
        if c.get() == 0 {
            c.set(layout.size())
        }
    });
    let apart = APART.with(|c| c.get());
    if let Some(k) = apart.iter().position(|&a| a == layout.size()) {
        OF_SIZE.with(|c| {
            let mut n = c.get();
            n[k] += 1;
            c.set(n)
        });
    } else {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout);
        // SAFETY: forwarded as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(Layout::from_size_align(new_size, layout.align()).unwrap_or(layout));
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
        let mut r = vm_render::BandRenderer::new(
            vm_render::Renderer::new(
                Camera::new(cfg.cameras[k].clone()),
                arm.clone(),
                &scene,
                cfg.group.marker_radius_m,
            ),
            4,
        );
        let mut frames = [vec![0u8; FRAME_PIXELS], vec![0u8; FRAME_PIXELS]];
        let mut t = tracker::MarkerTracker::new(params);
        // (frames the target was seen whole, of those the renderer showed
        // whole; frames until found again after each jump, worst)
        let (mut found, mut shown, mut refind, mut lost_since) = (0, 0, 0usize, None);
        let mut step = |i: usize| {
            let th = [0.3 + 1e-3 * i as f64, 0.9, 1.2, 0.6];
            let goal = (i % 100 < 80).then(|| goals[(i / 100) % 3]);
            let f = &mut frames[i % 2];
            let truth = r.render(&th, goal, f);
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
                target_any: [None; 3],
            };
            for (c, _) in stale.iter().enumerate().filter(|(_, &st)| st) {
                s.end_effector[c] = None;
                s.target[c] = None;
            }
            s.target_any = s.target;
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
                let old = self.ctl.on_route(done.id, done.result.map_err(|e| e.why));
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

/// Where a stage thread is: warming up, counting, or told to stop.
const WARM: u8 = 0;
const COUNTING: u8 = 1;
const STOP: u8 = 2;

/// What a stage's loop did while counting: steps, iceoryx2's allocations
/// (of the size of its per-loan shared state, and of a notifier's listener
/// table; see the test), and all other allocations.
type Counted = (u64, [u64; 2], u64);

/// The sizes of iceoryx2's own allocations in a loop.
#[derive(Clone, Copy, Debug)]
struct Iceoryx2Sizes {
    loan: usize,
    listener_table: usize,
}

/// Runs `stage` as `vm_node::run` does (wait, step, keep the heartbeat
/// alive) until told to stop; counts this thread's allocations while
/// counting, those of `loan_size` apart.
fn drive(
    mut node: vm_node::Node,
    mut stage: impl vm_node::Stage,
    phase: &AtomicU8,
    warmed: &AtomicU64,
    sizes: Iceoryx2Sizes,
) -> Counted {
    use vm_node::Wake;
    APART.with(|c| c.set([sizes.loan, sizes.listener_table]));
    let (mut steps, mut allocs) = (0, 0);
    let mut apart = OF_SIZE.with(|c| c.get());
    // The servo steps on its clock, not on events.
    let clocked = matches!(stage.wake(), Wake::At(_));
    loop {
        let p = phase.load(Ordering::Acquire);
        if p == STOP {
            let now = OF_SIZE.with(|c| c.get());
            return (steps, [now[0] - apart[0], now[1] - apart[1]], allocs);
        }
        if p == WARM {
            apart = OF_SIZE.with(|c| c.get());
        }
        let before = allocations();
        let event = match stage.wake() {
            Wake::At(t) => {
                vm_ipc::sleep_until_ns(t);
                false
            }
            Wake::Event(listener, until) => vm_ipc::wait_event_until(listener, until),
        };
        stage.step(&mut node, event).expect("a stage step");
        node.hb.keep_alive(vm_node::KEEP_ALIVE_NS);
        if p == COUNTING {
            steps += 1;
            allocs += allocations() - before;
        } else if event || clocked {
            warmed.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[test]
fn the_process_loops_do_not_allocate_with_their_ports() {
    // The six members' stages, each on its own thread with its own node
    // on one iceoryx2 prefix, drive the two-map scenario as the processes
    // do (the ports are opened once, before counting). Every cycle's
    // receiving, validating, working, loaning and sending is counted, on
    // each stage's own thread; the planner's thread is not a cycle thread.
    // (Opening a node installs the members' SIGTERM/SIGINT flag in this
    // test process: the test is bounded instead.)
    use vm_msgs::{controller_state, service, ControllerStatus, Header, RunId, SceneGoal};
    let prefix = format!("vmna{}_", std::process::id());
    let root = std::env::temp_dir().join(format!("vm-iox-na-{}", std::process::id()));
    std::env::set_var(vm_ipc::ENV_PREFIX, &prefix);
    std::env::set_var(vm_ipc::ENV_ROOT, &root);
    let cfg = cfg();
    let file = maps().clone();
    let (sc, start) = control::scenario(&cfg, &file, "two-map");
    let run = RunId(0x5eed);
    // iceoryx2 0.10 allocates on two paths of a loop. Every loaned sample
    // gets a heap object (an Arc of the chunk's shared state:
    // ChunkMutSharedState::new, called from Publisher::loan_uninit). And a
    // notifier that finds its event's listener list changed builds a new
    // table (ListenerConnections::populate_listener_channels): at its first
    // notify, and again when a listener comes or goes. Their sizes are
    // measured here; the loops' allocations of those sizes are counted
    // apart and bounded, every other allocation fails the test.
    let sizes = {
        let ipc = vm_ipc::Ipc::from_env("calibrate").unwrap();
        let p = ipc
            .publisher::<vm_msgs::Heartbeat>("visuomotor/test/calibrate")
            .unwrap();
        let before = allocations();
        let sample = p.loan_uninit().unwrap();
        assert_eq!(
            allocations() - before,
            1,
            "a loan made more than one allocation"
        );
        drop(sample);
        let loan = LAST_SIZE.with(|c| c.get());
        // On one of the group's own event services, as its stages open it:
        // the table's size follows the service's listener capacity.
        let n = ipc.notifier(service::event::CAMERA_FRAME).unwrap();
        let l = ipc.listener(service::event::CAMERA_FRAME).unwrap();
        let before = allocations();
        FIRST_SIZE.with(|c| c.set(0));
        let _ = n.notify();
        let table = FIRST_SIZE.with(|c| c.get());
        assert!(
            allocations() - before >= 1,
            "a notifier's first notify did not allocate"
        );
        drop((l, n));
        Iceoryx2Sizes {
            loan,
            listener_table: table,
        }
    };
    assert_ne!(sizes.loan, sizes.listener_table, "{sizes:?}");
    let phase = std::sync::Arc::new(AtomicU8::new(WARM));
    let turn = std::sync::Arc::new(AtomicU8::new(0));
    let warmed: Vec<_> = (0..6)
        .map(|_| std::sync::Arc::new(AtomicU64::new(0)))
        .collect();
    let config_path = std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/default.toml"
    ));
    // Each thread opens its node and its stage in the group's start order,
    // then drives it.
    type Make = Box<
        dyn FnOnce(
                &vm_node::Node,
            ) -> Box<dyn FnOnce(vm_node::Node, &AtomicU8, &AtomicU64) -> Counted>
            + Send,
    >;
    let mut members: Vec<(&str, Sender, Make)> = Vec::new();
    {
        let (world, group) = (cfg.world(), cfg.group.clone());
        let n = cfg.arm.joints.len();
        members.push((
            "servo",
            Sender::Servo,
            Box::new(move |node| {
                let hw = servo_sim::Hardware::new(&world, &group, &start[..n]);
                let s = servo_sim::stage::ServoStage::new(node, hw, n, group.period_us, false)
                    .unwrap()
                    .with_ahead(node, group.render_ahead_min_left)
                    .unwrap();
                Box::new(move |node, phase, warmed| drive(node, s, phase, warmed, sizes))
            }),
        ));
    }
    for k in 1..=3 {
        let (world, group) = (cfg.world(), cfg.group.clone());
        let sender = [Sender::Camera1, Sender::Camera2, Sender::Camera3][k - 1];
        members.push((
            ["camera1", "camera2", "camera3"][k - 1],
            sender,
            Box::new(move |node| {
                let s =
                    camera_sim::stage::CameraStage::new(node, &world, &group, k, false).unwrap();
                Box::new(move |node, phase, warmed| drive(node, s, phase, warmed, sizes))
            }),
        ));
    }
    {
        let group = cfg.group.clone();
        members.push((
            "tracker",
            Sender::Tracker,
            Box::new(move |node| {
                let s = tracker::stage::TrackerStage::new(node, &group, false).unwrap();
                Box::new(move |node, phase, warmed| drive(node, s, phase, warmed, sizes))
            }),
        ));
    }
    {
        let path = config_path.clone();
        members.push((
            "controller",
            Sender::Controller,
            Box::new(move |node| {
                let settings = som_controller::stage::Settings::load(&path).unwrap();
                let s = som_controller::stage::RouteStage::new(
                    node, &settings, file, None, false, false, false,
                )
                .unwrap();
                Box::new(move |node, phase, warmed| drive(node, s, phase, warmed, sizes))
            }),
        ));
    }
    // This thread is the supervisor: it shows the goal and watches the
    // controller's status; its
    // ports open first, as the supervisor's do.
    let ipc = vm_ipc::Ipc::from_env("supervisor").unwrap();
    let goals = ipc.publisher::<SceneGoal>(service::SCENE_GOAL).unwrap();
    let status = ipc
        .subscriber::<ControllerStatus>(service::CONTROLLER_STATUS)
        .unwrap();
    let threads: Vec<_> = members
        .into_iter()
        .enumerate()
        .map(|(i, (name, sender, make))| {
            let (phase, turn) = (phase.clone(), turn.clone());
            let warmed = warmed[i].clone();
            std::thread::spawn(move || {
                while turn.load(Ordering::Acquire) != i as u8 {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                let node = vm_node::Node::open(run, name, sender).unwrap();
                let go = make(&node);
                turn.fetch_add(1, Ordering::AcqRel);
                (name, go(node, &phase, &warmed))
            })
        })
        .collect();
    let t = std::time::Instant::now();
    while turn.load(Ordering::Acquire) < 6 {
        assert!(t.elapsed().as_secs() < 60, "the stages did not come up");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // Counting starts once every stage has worked 300 cycles: each port's
    // first use (a notifier's first look at its listeners allocates) is
    // behind it. An idle arm, no goal yet.
    while warmed.iter().any(|w| w.load(Ordering::Relaxed) < 300) {
        assert!(t.elapsed().as_secs() < 60, "the stages did not warm up");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    phase.store(COUNTING, Ordering::Release);
    let (mut reached, mut maps_used) = (false, Vec::new());
    let t = std::time::Instant::now();
    while !reached && t.elapsed().as_secs() < 30 {
        let g = SceneGoal {
            header: Header::new(run, Sender::Supervisor, 1, vm_ipc::now_ns()),
            goal_m: [sc.goal_m.x, sc.goal_m.y, sc.goal_m.z],
            goal_id: 1,
        };
        vm_ipc::send(&goals, g);
        while let Ok(Some(s)) = status.receive() {
            reached |= s.state == controller_state::REACHED;
            if s.map != 0 && maps_used.last() != Some(&s.map) {
                maps_used.push(s.map);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // A few cycles at the goal, counted too.
    std::thread::sleep(std::time::Duration::from_millis(100));
    phase.store(STOP, Ordering::Release);
    let counts: Vec<_> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    drop((goals, status, ipc));
    vm_ipc::remove_run_files(&prefix, Some(root.to_str().unwrap()));
    eprintln!(
        "per stage (steps, iceoryx2's [loans, listener tables] {sizes:?}, other allocations): {counts:?}; maps {maps_used:?}"
    );
    assert!(reached, "the goal was not reached; maps {maps_used:?}");
    // Map 2 first, map 1 at the goal; on a loaded machine stale frames
    // hand the leg to the other map and back now and then.
    assert!(
        maps_used.first() == Some(&2) && maps_used.last() == Some(&1),
        "the two-map route was not followed: {maps_used:?}"
    );
    for (name, (steps, [loans, tables], allocs)) in counts {
        assert!(steps > 500, "{name} stepped only {steps} times");
        assert_eq!(
            allocs, 0,
            "{name}'s loop allocated {allocs} times in {steps} steps"
        );
        // At most four messages a step (the servo: state, the next state
        // ahead, cycle report, heartbeat), one loan each, and a keep-alive
        // heartbeat now and then.
        assert!(
            loans <= 4 * steps + steps / 10,
            "{name}: {loans} loans in {steps} steps"
        );
        // No port comes or goes while counting, yet a notifier rebuilt its
        // table once in about 1 of 4 runs on a loaded machine: bounded,
        // not per cycle.
        assert!(
            tables <= 2,
            "{name}: {tables} listener tables in {steps} steps"
        );
    }
}
