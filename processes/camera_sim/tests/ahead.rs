//! A frame rendered ahead is sent only when the tick's state is the one it
//! shows; every frame the camera sends, ahead or at its tick, is bit for
//! bit a full render of the tick's state. The camera's stage is driven
//! step by step on a private iceoryx2 prefix, with this test as its servo:
//! slow motion and jumps, a goal that comes and moves, ticks with no state
//! ahead (a late command), ahead states that the tick then differs from
//! (the pose, the goal, the tick number) and ahead states that come late.

use camera_sim::stage::CameraStage;
use std::path::Path;
use vm_msgs::{service, CameraFrame, FrameTruth, Header, JointState, RunId, Sender, MAX_JOINTS};
use vm_node::{Node, Stage};
use vm_render::Renderer;
use vm_world::{Arm, Camera, Scene, Vec3, WorldSpec};

/// xorshift64: deterministic and dependency-free.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn state(run: RunId, seq: u64, joint_rad: &[f64], goal: Option<(u64, [f64; 3])>) -> JointState {
    let mut j = [0.0; MAX_JOINTS];
    j[..joint_rad.len()].copy_from_slice(joint_rad);
    let (goal_id, goal_m) = goal.unwrap_or((0, [0.0; 3]));
    JointState {
        header: Header::new(run, Sender::Servo, seq, vm_ipc::now_ns()),
        joint_rad: j,
        joint_velocity_radps: [0.0; MAX_JOINTS],
        clearance_m: [1.0; MAX_JOINTS],
        goal_m,
        n_joints: joint_rad.len() as u32,
        collision: 0,
        rejected_commands: 0,
        deadline_misses: 0,
        goal_id,
    }
}

fn truth_bits(t: &FrameTruth) -> [u64; 6] {
    [
        t.end_effector_uv_px[0].to_bits(),
        t.end_effector_uv_px[1].to_bits(),
        t.target_uv_px[0].to_bits(),
        t.target_uv_px[1].to_bits(),
        t.end_effector_whole as u64,
        t.target_whole as u64,
    ]
}

#[test]
fn a_frame_rendered_ahead_is_sent_only_for_its_state_and_every_frame_is_a_full_render() {
    let prefix = format!("vmcamahead{}_", std::process::id());
    let root = std::env::temp_dir().join(format!("vm-iox-camahead-{}", std::process::id()));
    std::env::set_var(vm_ipc::ENV_PREFIX, &prefix);
    std::env::set_var(vm_ipc::ENV_ROOT, &root);
    let config = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/default.toml"
    ));
    let doc = vm_node::load_document(config).unwrap();
    let world = WorldSpec::from_document(&doc).unwrap();
    let mut group = vm_node::load_group(&doc).unwrap();
    group.render_ahead = true;
    let n = world.arm.joints.len();
    let run = RunId(0xca11);
    let (ahead_seen, at_tick_seen) = {
        let servo = Node::open(run, "servo", Sender::Servo).unwrap();
        let states = servo
            .ipc
            .publisher::<JointState>(service::JOINT_STATE)
            .unwrap();
        let ahead = servo
            .ipc
            .publisher::<JointState>(service::JOINT_STATE_AHEAD)
            .unwrap();
        let mut node = Node::open(run, "camera1", Sender::Camera1).unwrap();
        let mut cam = CameraStage::new(&node, &world, &group, 1, false).unwrap();
        let frames = servo
            .ipc
            .subscriber::<CameraFrame>(service::CAMERA_FRAME[0])
            .unwrap();
        let full = Renderer::new(
            Camera::new(world.cameras[0].clone()),
            Arm::new(world.arm.clone()),
            &Scene::new(world.obstacles.clone()),
            group.marker_radius_m,
        );
        let mut want = vec![0u8; vm_msgs::FRAME_PIXELS];
        let mut rng = Rng(0x5eed_ca11);
        let mut pose = vec![0.0; n];
        let (mut want_ahead, mut want_at_tick) = (0u64, 0u64);
        let mut goal: Option<(u64, [f64; 3])> = None;
        let mut after_stale = false;
        for seq in 1..=400u64 {
            // Mostly slow motion, sometimes a jump (as while learning); held
            // still after a stale ahead state, which would show this tick.
            let step = if rng.next() < 0.05 { 0.8 } else { 0.01 };
            for q in pose.iter_mut().filter(|_| !after_stale) {
                *q = (*q + step * (rng.next() - 0.5)).clamp(-1.2, 1.2);
            }
            if seq % 60 == 20 && !after_stale {
                let id = goal.map_or(1, |(id, _)| id + 1);
                let g = [0.25 + 0.1 * rng.next(), 0.1 * (rng.next() - 0.5), 0.2];
                goal = Some((id, g));
            }
            let tick = state(run, seq, &pose, goal);
            // What the servo published ahead, if anything, and whether it
            // is the tick's state.
            let (ahead_state, matches) = match seq % 7 {
                _ if after_stale => (None, false),
                0 => (None, false),
                1 => {
                    let mut p = pose.clone();
                    p[n - 1] += 1e-9;
                    (Some(state(run, seq, &p, goal)), false)
                }
                2 => {
                    // Another goal (or one where there is none).
                    let other = goal.map_or((100, [0.3, 0.0, 0.2]), |(id, g)| (id + 100, g));
                    (Some(state(run, seq, &pose, Some(other))), false)
                }
                3 => (Some(state(run, seq + 1, &pose, goal)), false),
                _ => (Some(state(run, seq, &pose, goal)), true),
            };
            let mut tick = tick;
            if let Some(a) = ahead_state {
                assert!(vm_ipc::send(&ahead, a));
                cam.step(&mut node, true).unwrap();
                if seq % 11 == 0 {
                    // A second one for the same tick replaces the first.
                    let again = state(run, seq, &pose, goal);
                    assert!(vm_ipc::send(&ahead, again));
                    cam.step(&mut node, true).unwrap();
                }
                // The tick's own state is stamped after it.
                tick.header.stamp_ns = vm_ipc::now_ns();
            }
            let matches = matches || (seq % 11 == 0 && ahead_state.is_some());
            assert!(vm_ipc::send(&states, tick));
            cam.step(&mut node, true).unwrap();
            after_stale = seq % 13 == 0;
            if after_stale {
                // An ahead state computed before this tick was sent: for a
                // tick already past, it is not drawn (the next tick holds
                // this pose and has no state ahead: had it been drawn, it
                // would be sent then).
                let mut stale = state(run, seq + 1, &pose, goal);
                stale.header.stamp_ns = tick.header.stamp_ns - 1;
                assert!(vm_ipc::send(&ahead, stale));
                cam.step(&mut node, true).unwrap();
            }
            let s = frames.receive().unwrap().expect("a frame for every tick");
            let f = s.payload();
            assert_eq!(f.header.seq, seq);
            assert!(frames.receive().unwrap().is_none(), "one frame per tick");
            let g = tick
                .goal_id
                .gt(&0)
                .then(|| Vec3::new(tick.goal_m[0], tick.goal_m[1], tick.goal_m[2]));
            let truth = full.render(&pose, g, &mut want);
            if let Some(i) = f.pixels.iter().zip(&want).position(|(a, b)| a != b) {
                panic!(
                    "tick {seq} (ahead {}): pixel ({}, {}) is {}, a full render has {}",
                    f.ahead_ns > 0,
                    i % 512,
                    i / 512,
                    f.pixels[i],
                    want[i]
                );
            }
            assert_eq!(truth_bits(&f.truth), truth_bits(&truth), "tick {seq}");
            assert_eq!(
                f.ahead_ns > 0,
                matches,
                "tick {seq}: sent as rendered ahead?"
            );
            match matches {
                true => want_ahead += 1,
                false => want_at_tick += 1,
            }
        }
        assert_eq!(cam.frames_sent(), (want_ahead, want_at_tick));
        (want_ahead, want_at_tick)
    };
    vm_ipc::remove_run_files(&prefix, Some(root.to_str().unwrap()));
    assert!(
        ahead_seen > 150 && at_tick_seen > 150,
        "{ahead_seen} / {at_tick_seen}"
    );
}
