//! The tracker's stage: gathers each cycle's three frames, finds the
//! markers in each, and publishes the `Observation`. A camera whose frame
//! for the cycle has not arrived `frame_deadline_ratio` of the period after
//! the servo sent the `JointState` is marked stale for that cycle. A camera
//! that has sent nothing for [`WAIT_NO_MORE_AFTER`] cycles is not waited
//! for ([`Waiting`]): the observation goes out as soon as the others' frames
//! are in, until the camera is heard from again.

use crate::{MarkerTracker, TrackParams};
use vm_config::GroupConfig;
use vm_ipc::{now_ns, Listen, Notify, Pub, Sub};
use vm_msgs::{
    service, CameraFrame, Header, MarkerSighting, Observation, Sender, Trace, TrackerReport,
    NUM_CAMERAS,
};
use vm_node::{Node, Stage, Wake, KEEP_ALIVE_NS};

const CAMERAS: [Sender; NUM_CAMERAS] = [Sender::Camera1, Sender::Camera2, Sender::Camera3];

/// Cycles in a row published without a camera's frame, after which the
/// tracker no longer waits for it until its deadline.
pub const WAIT_NO_MORE_AFTER: u32 = 2;

/// Which cameras a cycle waits for. Waiting for a dead camera until the
/// frame deadline (0.6 of the period by default) every cycle leaves the
/// rest of the chain 0.4 of it while the camera is down: at a 500 µs
/// period in debug with camera 1 stopped, e2e p90 was 360 µs waiting and
/// 302-324 µs not. A camera is waited for again once any frame of it
/// arrives, in time or late, so one that is slow but alive is stale for a
/// cycle at most before it is.
#[derive(Debug, Default, Clone, Copy)]
pub struct Waiting {
    absent: [u32; NUM_CAMERAS],
    /// Wait for every camera until the deadline, silent or not.
    every: bool,
}

impl Waiting {
    /// Waiting for every camera's frame until the deadline, however long
    /// it has been silent: for `supervisor replay`, which never sends the
    /// frames of the cameras stale in the recording. Whether a silent
    /// camera is waited for otherwise depends on when its late frames came
    /// in the recorded run, which the replay does not reproduce; without
    /// this, a replayed cycle could go out before frames the replay was
    /// still sending (one way to the stale cameras a soak run of the
    /// recording test once replayed; that failure was not reproduced).
    pub fn every_camera() -> Self {
        Self {
            every: true,
            ..Self::default()
        }
    }

    /// Camera `c` sent a frame (for any cycle).
    pub fn heard(&mut self, c: usize) {
        self.absent[c] = 0;
    }

    /// A cycle went out with the frames `have`.
    pub fn published(&mut self, have: &[bool; NUM_CAMERAS]) {
        for (a, &h) in self.absent.iter_mut().zip(have) {
            *a = if h { 0 } else { a.saturating_add(1) };
        }
    }

    /// Whether a cycle with the frames `have` needs no more.
    pub fn complete(&self, have: &[bool; NUM_CAMERAS]) -> bool {
        have.iter()
            .zip(&self.absent)
            .all(|(&h, &a)| h || (!self.every && a >= WAIT_NO_MORE_AFTER))
    }
}

/// The cycle being gathered.
struct Cycle {
    seq: u64,
    stamp: u64,
    deadline_ns: u64,
    have: [bool; NUM_CAMERAS],
    obs: Observation,
    report: TrackerReport,
    exec_ns: u64,
}

/// The tracker of the cell.
pub struct TrackerStage {
    frames: [Sub<CameraFrame>; NUM_CAMERAS],
    wake: Listen,
    observations: Pub<Observation>,
    reports: Pub<TrackerReport>,
    done: Notify,
    trackers: [MarkerTracker; NUM_CAMERAS],
    deadline_ns: u64,
    bare: bool,
    cur: Option<Cycle>,
    published_stamp: u64,
    waiting: Waiting,
    /// Time spent asking frames' windows into the cache, not yet counted in
    /// a cycle's work: it goes to the cycle of the next frame taken.
    prefetch_ns: u64,
}

impl TrackerStage {
    /// The tracker with the group's settings; `bare` forwards frames
    /// without looking at them (the bare-chain benchmark).
    pub fn new(node: &Node, group: &GroupConfig, bare: bool) -> anyhow::Result<Self> {
        let params = TrackParams {
            search_radius_px: group.tracker_search_radius_px,
            partial_ratio: group.tracker_partial_ratio,
        };
        let ipc = &node.ipc;
        Ok(Self {
            frames: [
                ipc.subscriber(service::CAMERA_FRAME[0])?,
                ipc.subscriber(service::CAMERA_FRAME[1])?,
                ipc.subscriber(service::CAMERA_FRAME[2])?,
            ],
            wake: ipc.listener(service::event::CAMERA_FRAME)?,
            observations: ipc.publisher(service::OBSERVATION)?,
            reports: ipc.publisher(service::TRACKER_REPORT)?,
            done: ipc.notifier(service::event::OBSERVATION)?,
            trackers: [MarkerTracker::new(params); NUM_CAMERAS],
            deadline_ns: (group.frame_deadline_ratio * group.period_us as f64 * 1e3) as u64,
            bare,
            cur: None,
            published_stamp: 0,
            waiting: Waiting::default(),
            prefetch_ns: 0,
        })
    }

    /// Waits for every camera's frame until the deadline (see
    /// [`Waiting::every_camera`]).
    pub fn wait_for_every_camera(mut self) -> Self {
        self.waiting = Waiting::every_camera();
        self
    }

    /// A fresh cycle for the `JointState` sent at `stamp`, every camera
    /// stale until its frame comes.
    fn begin(&self, node: &Node, seq: u64, stamp: u64) -> Cycle {
        let run = node.run;
        Cycle {
            seq,
            stamp,
            deadline_ns: stamp + self.deadline_ns,
            have: [false; NUM_CAMERAS],
            obs: Observation {
                header: Header::new(run, Sender::Tracker, 0, 0),
                trace: Trace::default(),
                end_effector: [MarkerSighting::NONE; NUM_CAMERAS],
                target: [MarkerSighting::NONE; NUM_CAMERAS],
                stale: [1; NUM_CAMERAS],
                reserved: 0,
            },
            report: TrackerReport {
                header: Header::new(run, Sender::Tracker, 0, 0),
                error_px: [f64::NAN; 2 * NUM_CAMERAS],
                partial: 0,
                stale_mask: 0,
                ahead_ns: [0; NUM_CAMERAS],
                reserved: 0,
            },
            exec_ns: 0,
        }
    }

    /// Publishes a cycle's observation and report.
    fn publish(&mut self, node: &mut Node, mut k: Cycle) {
        let t_out = now_ns();
        k.obs.header = Header::new(node.run, Sender::Tracker, k.seq, t_out);
        k.obs.header.input_ns = k.obs.trace.tracker_in_ns;
        k.obs.trace.tracker_sent_ns = t_out;
        k.obs.trace.tracker_exec_ns = k.exec_ns;
        if vm_ipc::send(&self.observations, k.obs) {
            let _ = self.done.notify();
        }
        k.report.header = Header::new(node.run, Sender::Tracker, k.seq, t_out);
        k.report.stale_mask = (0..NUM_CAMERAS)
            .filter(|&c| !k.have[c])
            .fold(0, |m, c| m | (1 << c));
        vm_ipc::send(&self.reports, k.report);
        self.waiting.published(&k.have);
        node.hb.cycle();
        node.hb.beat(k.seq, k.exec_ns);
        self.published_stamp = k.stamp;
    }

    /// Takes camera `c`'s frame `f`, received at `t_in`, into the cycle it
    /// belongs to.
    fn take(&mut self, node: &mut Node, c: usize, f: &CameraFrame, t_in: u64) {
        // Cycles are told apart by the JointState's send stamp, which keeps
        // increasing when a restarted servo counts from 0 again.
        self.waiting.heard(c);
        let stamp = f.state_sent_ns;
        if stamp <= self.published_stamp {
            return;
        }
        if self.cur.as_ref().is_none_or(|k| stamp > k.stamp) {
            // A newer cycle began before the older one was complete (this
            // process was held up past its deadline): publish the older one
            // as it is, its missing cameras stale.
            if let Some(old) = self.cur.take() {
                self.publish(node, old);
            }
            self.cur = Some(self.begin(node, f.header.seq, stamp));
        }
        let bare = self.bare;
        let k = self.cur.as_mut().expect("set above");
        if stamp != k.stamp || k.have[c] {
            return;
        }
        let t0 = now_ns();
        k.have[c] = true;
        k.obs.stale[c] = 0;
        k.obs.trace.state_sent_ns = f.state_sent_ns;
        k.obs.trace.camera_in_ns[c] = f.header.input_ns;
        k.obs.trace.camera_sent_ns[c] = f.header.stamp_ns;
        k.obs.trace.camera_exec_ns[c] = f.exec_ns;
        k.report.ahead_ns[c] = f.ahead_ns;
        // When the frame was received, not when its turn came after the
        // others': the hop from the camera is the wake-up's, and the
        // tracker's work on all three is `tracker_exec_ns`.
        k.obs.trace.tracker_in_ns = t_in;
        k.exec_ns += std::mem::take(&mut self.prefetch_ns);
        if !bare {
            let [ee, tg] = self.trackers[c].find(&f.pixels);
            k.obs.end_effector[c] = ee;
            k.obs.target[c] = tg;
            let t = &f.truth;
            let err = |s: &MarkerSighting, truth: [f64; 2], whole: u32| match s.whole() {
                Some(uv) if whole == 1 => (uv[0] - truth[0]).hypot(uv[1] - truth[1]),
                _ => f64::NAN,
            };
            k.report.error_px[c] = err(&ee, t.end_effector_uv_px, t.end_effector_whole);
            k.report.error_px[NUM_CAMERAS + c] = err(&tg, t.target_uv_px, t.target_whole);
            k.report.partial += ee.partial + tg.partial;
        }
        k.exec_ns += now_ns() - t0;
    }
}

impl Stage for TrackerStage {
    /// Until the frame deadline of the cycle being gathered, else a while.
    fn wake(&self) -> Wake<'_> {
        let until = match &self.cur {
            Some(c) => c.deadline_ns,
            None => now_ns() + KEEP_ALIVE_NS,
        };
        Wake::Event(&self.wake, until)
    }

    fn step(&mut self, node: &mut Node, _event: bool) -> anyhow::Result<()> {
        // The first waiting frame of each camera (the cameras send on the
        // same CPU, ahead of this process, so a cycle's three are usually
        // all here): their windows are asked into the cache together, so
        // the first frame's scan waits on its lines while the others'
        // arrive. Then each camera's frames in order, as they came.
        // The receipt is stamped before the prefetches, which are the
        // tracker's work (counted in the next frame's cycle), not the hop's.
        let mut first: [Option<_>; NUM_CAMERAS] = Default::default();
        for (c, slot) in first.iter_mut().enumerate() {
            if let Ok(Some(sample)) = self.frames[c].receive() {
                *slot = Some(sample);
            }
        }
        let t_first = now_ns();
        if !self.bare {
            for (t, f) in self.trackers.iter().zip(&first) {
                if let Some(sample) = f {
                    t.prefetch(&sample.payload().pixels);
                }
            }
            self.prefetch_ns += now_ns() - t_first;
        }
        for (c, &from) in CAMERAS.iter().enumerate() {
            let mut held = first[c].take().map(|s| (s, t_first));
            while let Some((sample, t_in)) = held
                .take()
                .or_else(|| Some((self.frames[c].receive().ok().flatten()?, now_ns())))
            {
                let f = sample.payload();
                // Only this run's camera c, checked in place: a frame is
                // 256 KiB and is never copied.
                if let Err(why) = f.header.check_origin(node.run, from) {
                    node.hb.dropped.foreign(why);
                    continue;
                }
                // Cycles are ordered by the state's stamp: one ahead of
                // this host's clock (forged or corrupt) would make every
                // real frame after it look old.
                if f.validate().is_err()
                    || f.camera as usize != c + 1
                    || vm_ipc::from_the_future(f.state_sent_ns, now_ns())
                {
                    node.hb.dropped.invalid();
                    continue;
                }
                self.take(node, c, f, t_in);
            }
        }
        let ready = match &self.cur {
            Some(k) => self.waiting.complete(&k.have) || now_ns() >= k.deadline_ns,
            None => false,
        };
        if ready {
            let k = self.cur.take().expect("ready");
            self.publish(node, k);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_that_stopped_sending_is_not_waited_for_until_it_is_heard_again() {
        let mut w = Waiting::default();
        let (all, no_1) = ([true; 3], [false, true, true]);
        assert!(w.complete(&all));
        assert!(!w.complete(&no_1));
        // Camera 1 misses one deadline: a glitch, still waited for.
        w.published(&no_1);
        assert!(!w.complete(&no_1));
        // Two in a row: no longer waited for; the others are.
        w.published(&no_1);
        assert!(w.complete(&no_1));
        assert!(!w.complete(&[false, false, true]));
        // A frame of it, even for a cycle already gone: waited for again.
        w.heard(0);
        assert!(!w.complete(&no_1));
        // In time again: stays waited for.
        w.published(&all);
        w.published(&no_1);
        assert!(!w.complete(&no_1));
    }

    #[test]
    fn for_a_replay_every_camera_is_waited_for_however_long_silent() {
        let mut w = Waiting::every_camera();
        let no_1 = [false, true, true];
        for _ in 0..5 {
            w.published(&no_1);
        }
        assert!(!w.complete(&no_1));
        assert!(w.complete(&[true; 3]));
    }
}
