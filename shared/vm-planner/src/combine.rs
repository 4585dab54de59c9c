//! Combining image paths through the example-target database (Section 3.1,
//! 4.2 of the paper): no camera calibration anywhere.

use vm_cell::{TargetView, NUM_CAMERAS};

/// The examples one map can use: every learning target seen by both of its
/// cameras, as `[u_a, v_a, u_b, v_b]`.
#[derive(Clone, Debug)]
pub struct Examples {
    /// The two cameras, indices.
    pub cameras: [usize; 2],
    /// The 4-D points.
    pub points: Vec<[f64; 4]>,
}

/// The examples of `db` that both `cameras` see.
pub fn examples_for(db: &[TargetView], cameras: [usize; 2]) -> Examples {
    let points = db
        .iter()
        .filter_map(|v| {
            let a = v.image[cameras[0]]?;
            let b = v.image[cameras[1]]?;
            Some([a[0], a[1], b[0], b[1]])
        })
        .collect();
    Examples { cameras, points }
}

impl Examples {
    /// The example nearest to `q` (Euclidean in the 4-D input space).
    pub fn nearest(&self, q: [f64; 4]) -> Option<[f64; 4]> {
        self.nearest_weighted(q, [1.0, 1.0])
    }

    /// The example nearest to `q` with camera `k`'s squared distance
    /// weighted by `weight[k]`.
    pub fn nearest_weighted(&self, q: [f64; 4], weight: [f64; 2]) -> Option<[f64; 4]> {
        let d2 = |p: &[f64; 4]| {
            (0..4)
                .map(|k| weight[k / 2] * (p[k] - q[k]).powi(2))
                .sum::<f64>()
        };
        self.points
            .iter()
            .copied()
            .min_by(|a, b| d2(a).total_cmp(&d2(b)))
    }
}

/// Resamples a polyline at equal arc-length spacing; the result starts and
/// ends at the polyline's ends.
fn resample(path: &[[f64; 2]], spacing: f64) -> Vec<[f64; 2]> {
    let mut out = vec![path[0]];
    let mut carry = 0.0;
    for s in path.windows(2) {
        let (a, b) = (s[0], s[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let mut t = spacing - carry;
        while t <= len {
            let f = t / len;
            out.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            t += spacing;
        }
        carry = (carry + len) % spacing;
    }
    if out.last() != path.last() {
        out.push(*path.last().expect("non-empty"));
    }
    out
}

/// Mid-targets for a map from a path planned in one of its cameras and the
/// straight (shortest) path in the other, as the paper does.
///
/// The planned path is resampled every `spacing_px`; point k of n is paired
/// with the point at the same fraction k/n of the straight path from
/// `other_start` to `other_goal`. The pair is a 4-D point that need not
/// belong to any real 3-D point, so the nearest *example* is taken instead:
/// a learning target that was really seen there in both cameras. The
/// correspondence between the cameras comes from the examples, not from a
/// calibration. `planned_slot` says which camera of the map the path is in
/// (0 = its first, 1 = its second). Consecutive duplicates are dropped; the
/// exact goal is appended last.
///
/// `path_weight` weighs the planned camera's squared distance against the
/// other's. The paper's match is the plain 4-D distance (`1.0`). There, where
/// the examples thin out (they keep clear of the obstacles, so they do so
/// exactly along the obstacle's margin, where the path runs), the nearest
/// 4-D example can sit tens of pixels off the path in the planned camera,
/// to match a straight-line guess in the other camera: the mid-targets then
/// leave the collision-free path the potential chose. A weight above 1 keeps
/// them on the path and lets the other camera break ties.
pub fn mid_targets(
    planned: &[[f64; 2]],
    planned_slot: usize,
    other_start: [f64; 2],
    other_goal: [f64; 2],
    examples: &Examples,
    goal: [f64; 4],
    spacing_px: f64,
    path_weight: f64,
) -> Vec<[f64; 4]> {
    let mut weight = [1.0; 2];
    weight[planned_slot] = path_weight;
    if planned.is_empty() {
        return vec![goal];
    }
    let pts = resample(planned, spacing_px.max(0.5));
    let n = (pts.len() - 1).max(1) as f64;
    let mut out: Vec<[f64; 4]> = Vec::with_capacity(pts.len() + 1);
    for (k, p) in pts.iter().enumerate() {
        let f = k as f64 / n;
        let o = [
            other_start[0] + f * (other_goal[0] - other_start[0]),
            other_start[1] + f * (other_goal[1] - other_start[1]),
        ];
        let q = if planned_slot == 0 {
            [p[0], p[1], o[0], o[1]]
        } else {
            [o[0], o[1], p[0], p[1]]
        };
        if let Some(e) = examples.nearest_weighted(q, weight) {
            if out.last() != Some(&e) {
                out.push(e);
            }
        }
    }
    out.push(goal);
    out
}

/// The changeover point M of a two-map plan (Fig. 6): an example seen by all
/// three cameras, chosen to make `|start − M|` in the start's front camera
/// plus `|M − goal|` in the goal's front camera plus both legs in the top
/// camera as short as possible. `start` and `goal` are sightings (the end
/// effector and the goal marker).
pub fn choose_middle(
    db: &[TargetView],
    start: &[Option<[f64; 2]>; NUM_CAMERAS],
    start_front: usize,
    goal: &[Option<[f64; 2]>; NUM_CAMERAS],
    goal_front: usize,
    top: usize,
) -> Option<TargetView> {
    let d = |a: Option<[f64; 2]>, b: Option<[f64; 2]>| -> Option<f64> {
        let (a, b) = (a?, b?);
        Some(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
    };
    db.iter()
        .filter(|v| v.image.iter().all(Option::is_some))
        .filter_map(|v| {
            let cost = d(start[start_front], v.image[start_front])?
                + d(v.image[goal_front], goal[goal_front])?
                + d(start[top], v.image[top])?
                + d(v.image[top], goal[top])?;
            Some((cost, *v))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, v)| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_keeps_the_ends_and_the_spacing() {
        let r = resample(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], 3.0);
        assert_eq!(r.first(), Some(&[0.0, 0.0]));
        assert_eq!(r.last(), Some(&[10.0, 10.0]));
        for s in r.windows(2).take(r.len() - 2) {
            let d = ((s[1][0] - s[0][0]).powi(2) + (s[1][1] - s[0][1]).powi(2)).sqrt();
            assert!(d <= 3.0 + 1e-9, "{d}");
        }
    }

    #[test]
    fn mid_targets_are_examples_and_end_at_the_goal() {
        // Examples on a diagonal line in both cameras.
        let db: Vec<TargetView> = (0..=20)
            .map(|k| {
                let x = k as f64 * 5.0;
                TargetView {
                    image: [Some([x, 0.0]), None, Some([0.0, x])],
                }
            })
            .collect();
        let ex = examples_for(&db, [0, 2]);
        assert_eq!(ex.points.len(), 21);
        let goal = [100.0, 0.0, 0.0, 100.0];
        let mids = mid_targets(
            &[[0.0, 0.0], [100.0, 0.0]],
            0,
            [0.0, 0.0],
            [0.0, 100.0],
            &ex,
            goal,
            10.0,
            1.0,
        );
        assert_eq!(*mids.last().unwrap(), goal);
        for m in &mids[..mids.len() - 1] {
            assert!(ex.points.contains(m));
        }
        assert!(mids.len() >= 10);
    }

    #[test]
    fn a_path_weight_keeps_the_mid_targets_on_the_planned_path() {
        // Examples on the path (v = 0) at heights 0..100 in the other camera
        // that do not follow the straight guess, and one off the path
        // (v = 12) whose other-camera view matches the guess exactly.
        let mut db: Vec<TargetView> = (0..=10)
            .map(|k| TargetView {
                image: [Some([k as f64 * 10.0, 0.0]), None, Some([0.0, 40.0])],
            })
            .collect();
        db.push(TargetView {
            image: [Some([50.0, 12.0]), None, Some([0.0, 0.0])],
        });
        let ex = examples_for(&db, [0, 2]);
        let goal = [100.0, 0.0, 0.0, 0.0];
        let run = |w| {
            mid_targets(
                &[[0.0, 0.0], [100.0, 0.0]],
                0,
                [0.0, 0.0],
                [0.0, 0.0],
                &ex,
                goal,
                10.0,
                w,
            )
        };
        let off = |m: &Vec<[f64; 4]>| m.iter().any(|q| q[1] != 0.0);
        assert!(off(&run(1.0)), "the 4-D match takes the off-path example");
        assert!(
            !off(&run(16.0)),
            "weighted, every mid-target is on the path"
        );
    }

    #[test]
    fn middle_point_is_seen_by_all_cameras_and_between() {
        let db = vec![
            TargetView {
                image: [Some([0.0, 0.0]), None, Some([0.0, 0.0])],
            },
            TargetView {
                image: [Some([50.0, 0.0]), Some([50.0, 0.0]), Some([50.0, 0.0])],
            },
            TargetView {
                image: [Some([500.0, 0.0]), Some([500.0, 0.0]), Some([500.0, 0.0])],
            },
        ];
        let start = [None, Some([0.0, 0.0]), Some([0.0, 0.0])];
        let goal = [Some([100.0, 0.0]), None, Some([100.0, 0.0])];
        let m = choose_middle(&db, &start, 1, &goal, 0, 2).unwrap();
        assert_eq!(m.image[0], Some([50.0, 0.0]));
    }
}
