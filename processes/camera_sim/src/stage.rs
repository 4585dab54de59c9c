//! The camera's stage: each `JointState` wakes it; it renders the frame
//! straight into a loaned shared-memory sample and publishes it with the
//! tick's number.

use vm_config::GroupConfig;
use vm_ipc::{now_ns, Listen, Notify, Pub, Sub};
use vm_msgs::{service, CameraFrame, Header, JointState, Sender, FRAME_SIDE_PX};
use vm_node::{Node, Stage, Wake, KEEP_ALIVE_NS};
use vm_render::{BandRenderer, Renderer};
use vm_world::{Arm, Camera, Scene, Vec3, WorldSpec};

/// Camera `k` (1–3) of the cell.
pub struct CameraStage {
    states: Sub<JointState>,
    wake: Listen,
    frames: Pub<CameraFrame>,
    done: Notify,
    event: iceoryx2::prelude::EventId,
    renderer: BandRenderer,
    sender: Sender,
    k: usize,
    n: usize,
    bare: bool,
    last_stamp: u64,
}

/// Frame buffers the renderer remembers what it drew into: more than the
/// publisher's pool holds (three in turn, measured), so that none is drawn
/// whole again.
const FRAME_BUFFERS: usize = 16;

impl CameraStage {
    /// Frame buffers drawn into whole (first seen: the pool's size).
    pub fn fresh_buffers(&self) -> u64 {
        self.renderer.fresh_buffers
    }

    /// Camera `k` of `world`; ray-casts the scene once.
    pub fn new(
        node: &Node,
        world: &WorldSpec,
        group: &GroupConfig,
        k: usize,
        bare: bool,
    ) -> anyhow::Result<Self> {
        let renderer = BandRenderer::new(
            Renderer::new(
                Camera::new(world.cameras[k - 1].clone()),
                Arm::new(world.arm.clone()),
                &Scene::new(world.obstacles.clone()),
                group.marker_radius_m,
            ),
            FRAME_BUFFERS,
        );
        let ipc = &node.ipc;
        Ok(Self {
            states: ipc.subscriber(service::JOINT_STATE)?,
            wake: ipc.listener(service::event::JOINT_STATE)?,
            frames: ipc.publisher(service::CAMERA_FRAME[k - 1])?,
            done: ipc.notifier(service::event::CAMERA_FRAME)?,
            event: vm_ipc::camera_event(k),
            renderer,
            sender: [Sender::Camera1, Sender::Camera2, Sender::Camera3][k - 1],
            k,
            n: world.arm.joints.len(),
            bare,
            last_stamp: 0,
        })
    }
}

impl Stage for CameraStage {
    fn wake(&self) -> Wake<'_> {
        Wake::Event(&self.wake, now_ns() + KEEP_ALIVE_NS)
    }

    fn step(&mut self, node: &mut Node, event: bool) -> anyhow::Result<()> {
        if !event {
            return Ok(());
        }
        let hb = &mut node.hb;
        let Some(js) = vm_ipc::latest_from(&self.states, node.run, Sender::Servo, &mut hb.dropped)
        else {
            return Ok(());
        };
        let t_in = now_ns();
        let n = self.n;
        if js.validate().is_err() || js.n_joints as usize != n {
            hb.dropped.invalid();
            return Ok(());
        }
        if js.header.stamp_ns <= self.last_stamp {
            return Ok(());
        }
        self.last_stamp = js.header.stamp_ns;
        let goal = (js.goal_id > 0).then(|| Vec3::new(js.goal_m[0], js.goal_m[1], js.goal_m[2]));
        let Ok(sample) = self.frames.loan_uninit() else {
            return Ok(());
        };
        // SAFETY: every field of the frame is a plain number or byte array,
        // valid for any bit pattern, and all of them are written below.
        let mut sample = unsafe { sample.assume_init() };
        let f = sample.payload_mut();
        let truth = if self.bare {
            f.truth
        } else {
            self.renderer
                .render(&js.joint_rad[..n], goal, &mut f.pixels)
        };
        f.truth = truth;
        f.camera = self.k as u32;
        f.width_px = FRAME_SIDE_PX as u32;
        f.height_px = FRAME_SIDE_PX as u32;
        f.reserved = 0;
        f.state_sent_ns = js.header.stamp_ns;
        let t_out = now_ns();
        f.exec_ns = t_out - t_in;
        f.header = Header::new(node.run, self.sender, js.header.seq, t_out);
        f.header.input_ns = t_in;
        if sample.send().is_ok() {
            let _ = self.done.notify_with_custom_event_id(self.event);
        }
        hb.cycle();
        hb.beat(js.header.seq, t_out - t_in);
        Ok(())
    }
}
