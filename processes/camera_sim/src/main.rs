//! `camera_sim --camera K`: one simulated camera of the cell. Each time the
//! servo publishes a `JointState` it renders the frame straight into a
//! loaned shared-memory sample and publishes it with the tick's number.

use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use vm_ipc::{now_ns, Heartbeater, Ipc, ParentWatch, Termination};
use vm_msgs::{service, CameraFrame, JointState, Sender, FRAME_SIDE_PX};
use vm_world::{Arm, Camera, Scene, Vec3, WorldSpec};

/// A simulated camera of the visuo-motor cell (started by the supervisor).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// Which camera: 1 and 2 look from the sides, 3 from the top.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=3))]
    camera: u32,
    /// The cell's config file.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Publish frames without rendering (the bare-chain benchmark).
    #[arg(long)]
    bare: bool,
    /// Run without a supervisor (for debugging by hand): it then renders
    /// only for a standalone servo, never for a supervised run.
    #[arg(long)]
    standalone: bool,
}

fn main() {
    vm_ipc::init_logging();
    vm_ipc::run_main("camera_sim", || {
        let args: Args = vm_ipc::parse_args()?;
        run(&args)
    })
}

fn run(args: &Args) -> anyhow::Result<()> {
    let run = vm_ipc::member_run_id("camera_sim", args.standalone)?;
    let doc = vm_ipc::load_document(&args.config)?;
    let world = vm_ipc::config_part(WorldSpec::from_document(&doc))?;
    let group = vm_ipc::load_group(&doc)?;
    let k = args.camera as usize;
    let term = Termination::install();
    let mut parent = ParentWatch::new();
    let camera = Camera::new(world.cameras[k - 1].clone());
    let renderer = vm_render::Renderer::new(
        camera,
        Arm::new(world.arm.clone()),
        &Scene::new(world.obstacles.clone()),
        group.marker_radius_m,
    );
    let sender = [Sender::Camera1, Sender::Camera2, Sender::Camera3][k - 1];
    let ipc = Ipc::from_env(&format!("camera{k}"))?;
    let states = ipc.subscriber::<JointState>(service::JOINT_STATE)?;
    let wake = ipc.listener(service::event::JOINT_STATE)?;
    let frames = ipc.publisher::<CameraFrame>(service::CAMERA_FRAME[k - 1])?;
    let done = ipc.notifier(service::event::CAMERA_FRAME)?;
    let mut hb = Heartbeater::new(&ipc, run, sender)?;
    let event = vm_ipc::camera_event(k);
    let n = world.arm.joints.len();
    let mut last_seq = 0u64;
    let mut last_stamp = 0u64;
    let mut dirty = vm_render::DirtyTable::new(64);
    let mut fresh_buffers = 0u64;
    vm_ipc::enter_realtime();
    hb.beat(0, 0); // ready
    tracing::debug!(camera = k, "ready");
    while !term.requested() && !parent.orphaned() {
        if !vm_ipc::wait_event(&wake, Duration::from_millis(5)) {
            hb.keep_alive(last_seq, 5_000_000);
            continue;
        }
        let Some(js) = vm_ipc::latest_from(&states, run, Sender::Servo, &mut hb.dropped) else {
            continue;
        };
        let t_in = now_ns();
        if js.validate().is_err() || js.n_joints as usize != n {
            hb.dropped.invalid();
            continue;
        }
        if js.header.stamp_ns <= last_stamp {
            continue;
        }
        last_seq = js.header.seq;
        last_stamp = js.header.stamp_ns;
        let goal = (js.goal_id > 0 && js.goal_m.iter().all(|v| v.is_finite()))
            .then(|| Vec3::new(js.goal_m[0], js.goal_m[1], js.goal_m[2]));
        let Ok(sample) = frames.loan_uninit() else {
            continue;
        };
        // SAFETY: every field of the frame is a plain number or byte array,
        // valid for any bit pattern, and all of them are written below.
        let mut sample = unsafe { sample.assume_init() };
        let f = sample.payload_mut();
        let truth = if args.bare || !js.joint_rad[..n].iter().all(|v| v.is_finite()) {
            f.truth
        } else {
            let d = dirty.get(f.pixels.as_ptr() as usize);
            if !d.is_valid() {
                fresh_buffers += 1;
            }
            renderer.render_reusing(&js.joint_rad[..n], goal, &mut f.pixels, d)
        };
        f.truth = truth;
        f.camera = k as u32;
        f.width_px = FRAME_SIDE_PX as u32;
        f.height_px = FRAME_SIDE_PX as u32;
        f.reserved = 0;
        f.state_sent_ns = js.header.stamp_ns;
        let t_out = now_ns();
        f.exec_ns = t_out - t_in;
        f.header = vm_msgs::Header::new(run, sender, js.header.seq, t_out);
        f.header.input_ns = t_in;
        if sample.send().is_ok() {
            let _ = done.notify_with_custom_event_id(event);
        }
        hb.cycle();
        hb.beat(last_seq, t_out - t_in);
    }
    tracing::debug!(camera = k, frames = hb.cycles(), fresh_buffers, "stopped");
    drop(ipc);
    Ok(())
}
