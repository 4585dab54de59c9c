//! The camera's stage: each `JointState` wakes it; it renders the frame
//! straight into a loaned shared-memory sample and publishes it with the
//! tick's number.
//!
//! With `group.render_ahead` the servo also publishes the next tick's state
//! as soon as it knows it (when the tick's command came,
//! [`service::JOINT_STATE_AHEAD`]). The camera then renders that pose into a
//! loaned sample while the cycle idles, and at the tick only checks that the
//! tick's state is the one it drew (the same tick, joint angles and goal,
//! bit for bit) and sends it. A frame whose state changed in between (a
//! command that came late, a new goal, a restarted servo) is rendered at
//! the tick as before, so a frame is the same bit for bit either way. The
//! frame's `exec_ns` is the time from the tick's state to the send;
//! `ahead_ns` is the rendering done before it.

use vm_config::GroupConfig;
use vm_ipc::{now_ns, Listen, Notify, Pub, Sub};
use vm_msgs::{service, CameraFrame, Header, JointState, Sender, FRAME_SIDE_PX, MAX_JOINTS};
use vm_node::{Node, Stage, Wake, KEEP_ALIVE_NS};
use vm_render::{BandRenderer, Renderer};
use vm_world::{Arm, Camera, Scene, Vec3, WorldSpec};

type FrameSample =
    iceoryx2::sample_mut::SampleMut<iceoryx2::service::ipc::Service, CameraFrame, ()>;

/// A frame rendered ahead, held (loaned, unsent) until its tick.
struct Pending {
    sample: FrameSample,
    seq: u64,
    joint_rad: [f64; MAX_JOINTS],
    goal_m: [f64; 3],
    goal_id: u64,
    render_ns: u64,
}

impl Pending {
    /// The tick's state `js` is the one this frame shows: the same tick,
    /// joint angles and goal, bit for bit.
    fn shows(&self, js: &JointState, n: usize) -> bool {
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        js.header.seq == self.seq
            && same(&js.joint_rad[..n], &self.joint_rad[..n])
            && js.goal_id == self.goal_id
            && (js.goal_id == 0 || same(&js.goal_m, &self.goal_m))
    }
}

/// Camera `k` (1–3) of the cell.
pub struct CameraStage {
    states: Sub<JointState>,
    /// The next tick's state (`group.render_ahead`).
    ahead: Option<Sub<JointState>>,
    pending: Option<Pending>,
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
    /// Frames sent as rendered ahead, and rendered at the tick.
    sent_ahead: u64,
    rendered_at_tick: u64,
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

    /// Frames sent as rendered ahead, and frames rendered at their tick.
    pub fn frames_sent(&self) -> (u64, u64) {
        (self.sent_ahead, self.rendered_at_tick)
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
        let ahead = match group.render_ahead && !bare {
            true => Some(ipc.subscriber(service::JOINT_STATE_AHEAD)?),
            false => None,
        };
        Ok(Self {
            states: ipc.subscriber(service::JOINT_STATE)?,
            ahead,
            pending: None,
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
            sent_ahead: 0,
            rendered_at_tick: 0,
        })
    }

    /// Draws the frame of state `js` into `f` (all but the header and the
    /// stamps).
    fn draw(&mut self, js: &JointState, f: &mut CameraFrame) {
        let n = self.n;
        let goal = (js.goal_id > 0).then(|| Vec3::new(js.goal_m[0], js.goal_m[1], js.goal_m[2]));
        f.truth = if self.bare {
            f.truth
        } else {
            self.renderer
                .render(&js.joint_rad[..n], goal, &mut f.pixels)
        };
        f.camera = self.k as u32;
        f.width_px = FRAME_SIDE_PX as u32;
        f.height_px = FRAME_SIDE_PX as u32;
        f.ahead_ns = 0;
    }

    /// A loaned frame, drawn with state `js`.
    fn render(&mut self, js: &JointState) -> Option<FrameSample> {
        let sample = self.frames.loan_uninit().ok()?;
        // SAFETY: every field of the frame is a plain number or byte array,
        // valid for any bit pattern, and all of them are written (here and
        // by the caller, before it is sent).
        let mut sample = unsafe { sample.assume_init() };
        self.draw(js, sample.payload_mut());
        Some(sample)
    }

    /// The tick's state: sends the frame rendered ahead if it shows this
    /// state, else renders it now.
    fn tick(&mut self, node: &mut Node, js: JointState) {
        let t_in = now_ns();
        if !self.usable(node, &js, t_in) {
            return;
        }
        if js.header.stamp_ns <= self.last_stamp {
            return;
        }
        self.last_stamp = js.header.stamp_ns;
        let (mut sample, ahead_ns) = match self.pending.take() {
            Some(p) if p.shows(&js, self.n) => {
                self.sent_ahead += 1;
                (p.sample, p.render_ns)
            }
            other => {
                // Unsent, its buffer keeps what was drawn in it, as the
                // renderer remembers; it goes back to the pool first, so
                // that one loan at a time is enough.
                drop(other);
                self.rendered_at_tick += 1;
                let Some(s) = self.render(&js) else {
                    return;
                };
                (s, 0)
            }
        };
        let f = sample.payload_mut();
        f.ahead_ns = ahead_ns.min(u32::MAX as u64) as u32;
        f.state_sent_ns = js.header.stamp_ns;
        let t_out = now_ns();
        f.exec_ns = t_out - t_in;
        f.header = Header::new(node.run, self.sender, js.header.seq, t_out);
        f.header.input_ns = t_in;
        if sample.send().is_ok() {
            let _ = self.done.notify_with_custom_event_id(self.event);
        }
        let hb = &mut node.hb;
        hb.cycle();
        // The heartbeat's work is all of the frame's, ahead or not.
        hb.beat(js.header.seq, t_out - t_in + ahead_ns);
    }

    /// Whether state `js`, received at `now`, is one to draw: valid, for
    /// this arm, and not stamped ahead of this host's clock (forged or
    /// corrupt, it would make every real state after it look old). Counts
    /// it dropped otherwise.
    fn usable(&self, node: &mut Node, js: &JointState, now: u64) -> bool {
        let ok = js.validate().is_ok()
            && js.n_joints as usize == self.n
            && !vm_ipc::from_the_future(js.header.stamp_ns, now);
        if !ok {
            node.hb.dropped.invalid();
        }
        ok
    }

    /// The next tick's state: renders it now, to send at the tick.
    fn render_ahead(&mut self, node: &mut Node, a: JointState) {
        if !self.usable(node, &a, now_ns()) {
            return;
        }
        // Computed after the last tick this camera sent (else it is for a
        // tick already past).
        if a.header.stamp_ns <= self.last_stamp {
            return;
        }
        self.pending = None;
        let t0 = now_ns();
        let Some(sample) = self.render(&a) else {
            return;
        };
        self.pending = Some(Pending {
            sample,
            seq: a.header.seq,
            joint_rad: a.joint_rad,
            goal_m: a.goal_m,
            goal_id: a.goal_id,
            render_ns: now_ns() - t0,
        });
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
        let run = node.run;
        // The tick's state first: its frame is what the cycle waits for.
        let js = vm_ipc::latest_from(&self.states, run, Sender::Servo, &mut node.hb.dropped);
        if let Some(js) = js {
            self.tick(node, js);
        }
        // Then the next tick's, drawn while the cycle idles.
        let next = match &self.ahead {
            Some(sub) => vm_ipc::latest_from(sub, run, Sender::Servo, &mut node.hb.dropped),
            None => None,
        };
        if let Some(a) = next {
            self.render_ahead(node, a);
        }
        Ok(())
    }
}
