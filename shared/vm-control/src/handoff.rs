//! Handing a route request to the planner thread with the cycle's camera
//! frames, from which the planner takes the obstacle regions. The frames
//! are copied into buffers that travel to the planner and back, so the
//! cycle thread allocates nothing.

use crate::{Frames, PlanJob, RouteRequest};
use vm_cell::NUM_CAMERAS;

/// The cycle thread's side of the frame hand-off.
pub struct FrameHandoff {
    buffers: Option<Frames>,
    waiting: Option<RouteRequest>,
    /// Cameras whose obstacle region the planner has from an earlier frame.
    have_mask: [bool; NUM_CAMERAS],
}

impl FrameHandoff {
    /// A hand-off with one set of frame buffers of `pixels` each (allocated
    /// here, once).
    pub fn new(pixels: usize) -> Self {
        Self {
            buffers: Some(Box::new(std::array::from_fn(|_| vec![0u8; pixels]))),
            waiting: None,
            have_mask: [false; NUM_CAMERAS],
        }
    }

    /// A route is wanted for `request` (a newer request replaces a waiting
    /// one).
    pub fn request(&mut self, request: RouteRequest) {
        self.waiting = Some(request);
    }

    /// The planner gave the buffers back.
    pub fn returned(&mut self, frames: Frames) {
        self.buffers = Some(frames);
    }

    /// Whether a request waits for its frames.
    pub fn waiting(&self) -> bool {
        self.waiting.is_some()
    }

    /// The job to send the planner, if a request waits and the buffers are
    /// here. `newest(c, buf)` copies camera `c`'s newest frame into `buf`
    /// and says whether there was one. A camera that has never delivered a
    /// frame (a restarted controller's first cycles) would leave its
    /// obstacle region empty: then the request keeps waiting, the command
    /// holding, until every camera has given one.
    pub fn offer(&mut self, mut newest: impl FnMut(usize, &mut [u8]) -> bool) -> Option<PlanJob> {
        self.waiting?;
        let mut buf = self.buffers.take()?;
        let mut fresh = [false; NUM_CAMERAS];
        for (c, f) in fresh.iter_mut().enumerate() {
            *f = newest(c, &mut buf[c]);
        }
        if (0..NUM_CAMERAS).any(|c| !fresh[c] && !self.have_mask[c]) {
            self.buffers = Some(buf);
            return None;
        }
        for (have, f) in self.have_mask.iter_mut().zip(fresh) {
            *have |= f;
        }
        let request = self.waiting.take()?;
        Some(PlanJob::Plan {
            request,
            frames: Some((buf, fresh)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ask(id: u64) -> RouteRequest {
        RouteRequest {
            id,
            from: [None; NUM_CAMERAS],
            to: [None; NUM_CAMERAS],
            aside: false,
        }
    }

    #[test]
    fn a_request_waits_until_every_camera_has_given_a_frame() {
        let mut h = FrameHandoff::new(4);
        assert!(h.offer(|_, _| true).is_none(), "nothing asked");
        h.request(ask(1));
        // Camera 2 has no frame yet: the request waits, the buffers stay.
        assert!(h.offer(|c, _| c != 1).is_none());
        assert!(h.waiting());
        let job = h.offer(|c, buf| {
            buf.fill(c as u8 + 1);
            true
        });
        let Some(PlanJob::Plan {
            request,
            frames: Some((buf, fresh)),
        }) = job
        else {
            panic!("no job");
        };
        assert_eq!(request.id, 1);
        assert_eq!(fresh, [true; NUM_CAMERAS]);
        assert_eq!(buf[2], vec![3u8; 4]);
        // The buffers are with the planner: the next request waits for them.
        h.request(ask(2));
        assert!(h.offer(|_, _| true).is_none());
        h.returned(buf);
        // Now camera 1 may be stale: its region is known from before.
        let job = h.offer(|c, _| c != 0);
        assert!(matches!(job, Some(PlanJob::Plan { request, .. }) if request.id == 2));
    }
}
