//! Online learning through the loop (`som_controller --learn N`): the
//! learner runs on its own thread against a [`Cell`] whose moves go through
//! the process group. A move commands the arm, waits until the servo reports
//! it still, and measures the end effector in the next cycle's images; a
//! target is whatever the cameras show once the supervisor has placed the
//! next target marker. The cycle thread keeps answering every tick.

use crossbeam_channel::{bounded, Receiver, Sender};
use rand::SeedableRng;
use std::path::PathBuf;
use vm_cell::{Cell, Measurement, TargetView, MAX_JOINTS, NUM_CAMERAS};
use vm_control::{learn_stream, streams, LearnSetup};
use vm_msgs::{JointState, Observation};

/// Cycles a shown target, or the arm still at a commanded pose, is watched
/// before it is taken as the cameras see it, whole or not. The tracker finds
/// a marker that jumped out of its search window within 8 cycles (one
/// stripe of the frame a cycle) and measures it in the next; a marker still
/// missing after this is hidden.
const PATIENCE: u32 = 12;

/// From the learner thread to the cycle thread.
pub enum ToCycle {
    /// Command this pose and measure it once still.
    Move([f64; MAX_JOINTS]),
    /// Show me target number `k` (1-based; the supervisor places it).
    Target(u64),
    /// Learning is over (the map file is written, or why not).
    Finished(Result<u64, String>),
}

/// From the cycle thread to the learner thread.
pub enum FromCycle {
    /// The pose reached and what the cameras saw.
    Measured(Measurement),
    /// The target as the cameras see it.
    Target(TargetView),
}

/// The group as the learner's cell.
struct GroupCell {
    n: usize,
    to: Sender<ToCycle>,
    from: Receiver<FromCycle>,
}

/// The cycle thread has gone.
#[derive(Debug)]
pub struct Stopped;

impl Cell for GroupCell {
    type Error = Stopped;

    fn n_joints(&self) -> usize {
        self.n
    }

    fn move_to(&mut self, theta_rad: &[f64]) -> Result<Measurement, Stopped> {
        let mut t = [0.0; MAX_JOINTS];
        t[..self.n].copy_from_slice(&theta_rad[..self.n]);
        self.to.send(ToCycle::Move(t)).map_err(|_| Stopped)?;
        match self.from.recv() {
            Ok(FromCycle::Measured(m)) => Ok(m),
            _ => Err(Stopped),
        }
    }
}

/// Starts the learner thread: `total` targets, from `start` maps or fresh
/// ones, the result saved to `save`, marked as trained on `cell`.
pub fn spawn(
    setup: LearnSetup,
    n: usize,
    start: Option<[vm_som::Map; 2]>,
    total: usize,
    seed: u64,
    save: PathBuf,
    fingerprint: vm_config::CellFingerprint,
) -> (Sender<FromCycle>, Receiver<ToCycle>) {
    let (to_cycle, from_learner) = bounded::<ToCycle>(2);
    let (to_learner, from_cycle) = bounded::<FromCycle>(2);
    std::thread::Builder::new()
        .name("learner".into())
        .spawn(move || {
            vm_control::normal_scheduling();
            let mut cell = GroupCell {
                n,
                to: to_cycle.clone(),
                from: from_cycle,
            };
            let (tx, rx) = (to_cycle.clone(), cell.from.clone());
            let targets = (1..=total as u64).map_while(move |k| {
                tx.send(ToCycle::Target(k)).ok()?;
                match rx.recv() {
                    Ok(FromCycle::Target(v)) => Some(v),
                    _ => None,
                }
            });
            let mut rng =
                rand_pcg::Pcg64Mcg::seed_from_u64(streams::derive(seed, streams::LEARNER));
            let result = learn_stream(
                &mut cell,
                &setup,
                start,
                targets,
                total,
                &mut rng,
                |_, _| {},
            )
            .map_err(|e| match e {
                vm_control::learn::LearnError::Setup(s) => s,
                vm_control::learn::LearnError::Cell(_) => "the cycle thread stopped".into(),
            })
            .and_then(|l| {
                let n = l.views.len() as u64;
                let file = vm_mapfile::MapFile {
                    seed,
                    training_targets: n,
                    cell: fingerprint,
                    maps: l.maps,
                    database: l.views,
                };
                file.save(&save)
                    .map_err(|e| format!("writing {}: {e}", save.display()))?;
                Ok(n)
            });
            let _ = to_cycle.send(ToCycle::Finished(result));
        })
        .expect("spawn the learner thread");
    (to_learner, from_learner)
}

/// The cycle thread's side of online learning.
pub struct LearnLoop {
    to: Sender<FromCycle>,
    from: Receiver<ToCycle>,
    n: usize,
    command: Option<[f64; MAX_JOINTS]>,
    moving_since: Option<u64>,
    still_ticks: u32,
    wanted: Option<u64>,
    target_cycles: u32,
    /// Targets asked for so far.
    pub targets: u64,
    /// Moves measured so far.
    pub moves: u64,
    /// `Some` once learning is over.
    pub finished: Option<Result<u64, String>>,
}

impl LearnLoop {
    /// The cycle side of a learner thread.
    pub fn new(to: Sender<FromCycle>, from: Receiver<ToCycle>, n: usize) -> Self {
        Self {
            to,
            from,
            n,
            command: None,
            moving_since: None,
            still_ticks: 0,
            wanted: None,
            target_cycles: 0,
            targets: 0,
            moves: 0,
            finished: None,
        }
    }

    /// The target number the supervisor should show (0: none).
    pub fn wanted(&self) -> u64 {
        self.wanted.unwrap_or(0)
    }

    /// One cycle: takes the learner's requests and answers them from this
    /// cycle's observation and joint state; returns the command.
    pub fn step(&mut self, obs: &Observation, js: &JointState) -> [f64; MAX_JOINTS] {
        if self.command.is_none() {
            self.command = Some(js.joint_rad);
        }
        if self.moving_since.is_none() && self.wanted.is_none() && self.finished.is_none() {
            match self.from.try_recv() {
                Ok(ToCycle::Move(t)) => {
                    self.command = Some(t);
                    self.moving_since = Some(js.header.seq);
                    self.still_ticks = 0;
                }
                Ok(ToCycle::Target(k)) => {
                    self.wanted = Some(k);
                    self.targets = k;
                }
                Ok(ToCycle::Finished(r)) => self.finished = Some(r),
                Err(_) => {}
            }
        }
        let sightings = |s: &[vm_msgs::MarkerSighting; NUM_CAMERAS]| {
            std::array::from_fn(|c| {
                if obs.stale[c] != 0 {
                    None
                } else {
                    s[c].whole()
                }
            })
        };
        let same_tick = obs.header.seq == js.header.seq;
        if let Some(since) = self.moving_since {
            let still = js.joint_velocity_radps[..self.n].iter().all(|&v| v == 0.0);
            self.still_ticks = if still { self.still_ticks + 1 } else { 0 };
            // The command reaches the servo a tick after it is sent. Measured
            // once every camera sees the end effector, or after the
            // patience: taken at the first still tick, a marker that jumped
            // was still being searched for in most frames, and the learner
            // saw too little to learn from (1,000 targets learned online
            // gave 910 px where offline gave 4.7 px).
            let ee = sightings(&obs.end_effector);
            let seen = ee.iter().all(Option::is_some) || self.still_ticks >= PATIENCE;
            if same_tick && js.header.seq >= since + 2 && self.still_ticks >= 1 && seen {
                let mut m = Measurement::nothing_seen(self.n);
                m.joint_rad = js.joint_rad;
                m.clearance_m = js.clearance_m;
                m.end_effector = ee;
                self.moving_since = None;
                self.moves += 1;
                let _ = self.to.try_send(FromCycle::Measured(m));
            }
        }
        if let Some(k) = self.wanted {
            if same_tick && js.goal_id == k {
                // Shown: take it once every camera sees it whole, or as it
                // is after the patience (then it is hidden somewhere, and
                // the learner decides what it can use). Taken as soon as
                // one map's cameras saw it, the other camera's tracker was
                // mostly still searching, and map 2 learned from few
                // targets.
                let image = sightings(&obs.target);
                self.target_cycles += 1;
                let whole = image.iter().all(Option::is_some);
                if whole || self.target_cycles >= PATIENCE {
                    self.wanted = None;
                    self.target_cycles = 0;
                    let _ = self.to.try_send(FromCycle::Target(TargetView { image }));
                }
            }
        }
        self.command.expect("set above")
    }
}
