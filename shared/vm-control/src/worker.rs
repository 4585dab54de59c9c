//! The planner thread: routes are planned here, never on the cycle thread.
//! Frames come in recycled buffers, so the cycle thread does not allocate to
//! hand them over; old routes come back here to be dropped.

use crate::controller::RouteRequest;
use crate::route::{plan_aside, plan_route, Route, RouteContext, RouteError, RouteParams};
use crossbeam_channel::{bounded, Receiver, Sender};
use std::sync::Arc;
use std::time::Instant;
use vm_cell::NUM_CAMERAS;
use vm_planner::Mask;
use vm_som::Map;

/// Camera images for the obstacle masks, `side × side` codes each, reused
/// between jobs.
pub type Frames = Box<[Vec<u8>; NUM_CAMERAS]>;

/// Work for the planner thread.
pub enum PlanJob {
    /// Plan a route; `frames` (if any) update the obstacle regions first,
    /// for the cameras marked in `fresh`.
    Plan {
        /// The request.
        request: RouteRequest,
        /// Images to take the obstacle regions from.
        frames: Option<(Frames, [bool; NUM_CAMERAS])>,
    },
    /// A route that is no longer needed, to be dropped here.
    Drop(Route),
}

/// The planner thread's answer.
pub struct PlanDone {
    /// The request's number.
    pub id: u64,
    /// The route, or why there is none.
    pub result: Result<Route, RouteError>,
    /// Planning time, ms.
    pub ms: f64,
    /// The frame buffers, back for reuse.
    pub frames: Option<Frames>,
}

/// The obstacle region of a frame: every pixel with code `code` is set, and
/// so is every pixel already set in `union` (the obstacle is static, and a
/// link in front of it in one frame must not open a hole).
pub fn mask_from_codes(pixels: &[u8], side: usize, code: u8, union: Option<&Mask>) -> Mask {
    let mut m = match union {
        Some(u) => u.clone(),
        None => Mask::new(side, side),
    };
    for (i, &p) in pixels.iter().enumerate().take(side * side) {
        if p == code {
            m.set(i % side, i / side, true);
        }
    }
    m
}

/// Handles to the planner thread.
pub struct PlannerThread {
    /// Jobs in.
    pub jobs: Sender<PlanJob>,
    /// Answers out.
    pub done: Receiver<PlanDone>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl PlannerThread {
    /// Starts the planner thread. `obstacle_code` is the pixel code of
    /// obstacles in the frames; `plan_camera` forces the camera one-map
    /// routes are planned in.
    pub fn spawn(
        maps: Arc<[Map; 2]>,
        mut ctx: RouteContext,
        params: RouteParams,
        side: usize,
        obstacle_code: u8,
        plan_camera: Option<usize>,
    ) -> Self {
        let (jobs, rx) = bounded::<PlanJob>(4);
        let (tx, done) = bounded::<PlanDone>(4);
        let handle = std::thread::Builder::new()
            .name("planner".into())
            .spawn(move || {
                normal_scheduling();
                let mut seen_mask = [false; NUM_CAMERAS];
                for job in rx {
                    match job {
                        PlanJob::Drop(r) => drop(r),
                        PlanJob::Plan { request, frames } => {
                            let t = Instant::now();
                            let mut back = None;
                            if let Some((f, fresh)) = frames {
                                for c in 0..NUM_CAMERAS {
                                    if fresh[c] {
                                        let union = seen_mask[c].then(|| &ctx.masks(c).0);
                                        let m = mask_from_codes(&f[c], side, obstacle_code, union);
                                        ctx.set_mask(c, m);
                                        seen_mask[c] = true;
                                    }
                                }
                                back = Some(f);
                            }
                            tracing::debug!(
                                "request {}: {} from {:?} to {:?}",
                                request.id,
                                if request.aside { "step aside" } else { "route" },
                                request.from,
                                request.to
                            );
                            let result = if request.aside {
                                plan_aside(&ctx, &params, &maps, &request.from, &request.to)
                            } else {
                                plan_route(
                                    &ctx,
                                    &params,
                                    &maps,
                                    &request.from,
                                    &request.to,
                                    plan_camera,
                                )
                            };
                            if let Err(e) = &result {
                                // Here, not on the cycle thread, which
                                // only takes the kind of failure.
                                tracing::warn!("request {}: {e}", request.id);
                            }
                            let reply = PlanDone {
                                id: request.id,
                                result,
                                ms: t.elapsed().as_secs_f64() * 1e3,
                                frames: back,
                            };
                            if tx.send(reply).is_err() {
                                return;
                            }
                        }
                    }
                }
            })
            .expect("spawn the planner thread");
        Self {
            jobs,
            done,
            handle: Some(handle),
        }
    }
}

impl Drop for PlannerThread {
    fn drop(&mut self) {
        let (dead, _) = bounded(0);
        self.jobs = dead;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Puts the calling thread under normal scheduling: a member of the group
/// may run `SCHED_FIFO`, and a planning job of tens of milliseconds must not
/// hold a core against the cycle.
pub fn normal_scheduling() {
    let p = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &p);
    }
}
