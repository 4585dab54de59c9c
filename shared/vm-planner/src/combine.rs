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
        // Each distance once (a `min_by` on distances computes two per
        // comparison); the first of equal minima wins, as with `min_by`.
        let mut best: Option<(f64, [f64; 4])> = None;
        for p in &self.points {
            let d = d2(p);
            if best.is_none_or(|(b, _)| d.total_cmp(&b).is_lt()) {
                best = Some((d, *p));
            }
        }
        best.map(|(_, p)| p)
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

/// How [`mid_targets`] takes its points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MidTargetSpacing {
    /// Along the planned path, this far apart, px.
    pub spacing_px: f64,
    /// The planned camera's weight in the match to an example (1 = the
    /// paper's 4-D distance).
    pub path_weight: f64,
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
    spacing: MidTargetSpacing,
) -> Vec<[f64; 4]> {
    let MidTargetSpacing {
        spacing_px,
        path_weight,
    } = spacing;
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

/// Neighbours [`complete_view`] fits its local affine map to.
const COMPLETE_NEIGHBOURS: usize = 16;

/// Where the one camera that does not see a point would see it, from the
/// two that do, through the example database: no calibration, only the
/// correspondences the examples carry (as the paper links the cameras).
///
/// The examples nearest to the point in the two seeing cameras (their 4-D
/// distance) that all three cameras saw are fitted with an affine map from
/// those two cameras' coordinates to the third's, which is evaluated at the
/// point. Two cameras fix a 3-D point, so the third camera's image of it is a
/// smooth function of theirs. Returns the completed view and the fit's RMS
/// residual, px; `None` unless exactly one camera is missing, or when the
/// neighbours lie farther than `max_px` from the point (it is outside the
/// database) or do not span an affine fit.
pub fn complete_view(
    db: &[TargetView],
    seen: &[Option<[f64; 2]>; NUM_CAMERAS],
    max_px: f64,
) -> Option<([Option<[f64; 2]>; NUM_CAMERAS], f64)> {
    let missing: Vec<usize> = (0..NUM_CAMERAS).filter(|&c| seen[c].is_none()).collect();
    let &[m] = missing.as_slice() else {
        return None;
    };
    let known: Vec<usize> = (0..NUM_CAMERAS).filter(|&c| c != m).collect();
    let (ka, kb) = (known[0], known[1]);
    let (qa, qb) = (seen[ka]?, seen[kb]?);
    let x_of = |v: &TargetView| -> Option<([f64; 4], [f64; 2])> {
        let (a, b, y) = (v.image[ka]?, v.image[kb]?, v.image[m]?);
        Some(([a[0] - qa[0], a[1] - qa[1], b[0] - qb[0], b[1] - qb[1]], y))
    };
    let d2 = |x: &[f64; 4]| x.iter().map(|e| e * e).sum::<f64>();
    // The k nearest by a bounded insertion (the database has ~10^4 entries).
    let mut best: Vec<(f64, [f64; 4], [f64; 2])> = Vec::with_capacity(COMPLETE_NEIGHBOURS + 1);
    for (x, y) in db.iter().filter_map(x_of) {
        let d = d2(&x);
        if best.len() < COMPLETE_NEIGHBOURS || d < best[best.len() - 1].0 {
            let at = best.partition_point(|e| e.0 <= d);
            best.insert(at, (d, x, y));
            best.truncate(COMPLETE_NEIGHBOURS);
        }
    }
    if best.len() < COMPLETE_NEIGHBOURS || best[best.len() - 1].0.sqrt() > max_px {
        return None;
    }
    // Least squares y = b + A x over the neighbours (x centred on the
    // point, so the prediction is b): normal equations of [1, x] (5 x 5).
    let mut ata = [[0.0f64; 5]; 5];
    let mut aty = [[0.0f64; 2]; 5];
    for (_, x, y) in &best {
        let r = [1.0, x[0], x[1], x[2], x[3]];
        for i in 0..5 {
            for j in 0..5 {
                ata[i][j] += r[i] * r[j];
            }
            aty[i][0] += r[i] * y[0];
            aty[i][1] += r[i] * y[1];
        }
    }
    // Two cameras' images of 3-D points fill only a 3-D part of their 4-D
    // space, so the normal equations are singular along the fourth: a ridge
    // too small to bias the fit picks the least-norm slope there.
    let ridge = 1e-9 * (1..5).map(|i| ata[i][i]).fold(0.0, f64::max);
    for (i, row) in ata.iter_mut().enumerate().skip(1) {
        row[i] += ridge;
    }
    let coef = solve5(ata, aty)?;
    let mut sq = 0.0;
    for (_, x, y) in &best {
        let r = [1.0, x[0], x[1], x[2], x[3]];
        for k in 0..2 {
            let p: f64 = (0..5).map(|i| r[i] * coef[i][k]).sum();
            sq += (p - y[k]).powi(2);
        }
    }
    let mut out = *seen;
    out[m] = Some([coef[0][0], coef[0][1]]);
    Some((out, (sq / best.len() as f64).sqrt()))
}

/// Solves `a x = b` (5 x 5, two right-hand sides) by Gaussian elimination
/// with partial pivoting; `None` if `a` is singular.
fn solve5(mut a: [[f64; 5]; 5], mut b: [[f64; 2]; 5]) -> Option<[[f64; 2]; 5]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for col in 0..5 {
        let piv = (col..5).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() <= 1e-15 * scale {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        let (pa, pb) = (a[col], b[col]);
        for (ar, br) in a.iter_mut().zip(b.iter_mut()).skip(col + 1) {
            let f = ar[col] / pa[col];
            for (x, p) in ar.iter_mut().zip(&pa).skip(col) {
                *x -= f * p;
            }
            for (x, p) in br.iter_mut().zip(&pb) {
                *x -= f * p;
            }
        }
    }
    let mut x = [[0.0; 2]; 5];
    for row in (0..5).rev() {
        for k in 0..2 {
            let s: f64 = (row + 1..5).map(|j| a[row][j] * x[j][k]).sum();
            x[row][k] = (b[row][k] - s) / a[row][row];
        }
    }
    Some(x)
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
    fn the_nearest_example_is_the_first_of_equals_and_weighted() {
        let ex = Examples {
            cameras: [0, 2],
            points: vec![
                [5.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 3.0, 0.0],
                [0.0, 0.0, -3.0, 0.0],
                [0.0, 0.0, 0.0, 3.0],
            ],
        };
        let q = [0.0; 4];
        assert_eq!(ex.nearest(q), Some([0.0, 0.0, 3.0, 0.0]));
        // Camera 2's distance weighted up: the point off in camera 1 wins.
        assert_eq!(
            ex.nearest_weighted(q, [1.0, 4.0]),
            Some([5.0, 0.0, 0.0, 0.0])
        );
        let none = Examples {
            cameras: [0, 2],
            points: Vec::new(),
        };
        assert_eq!(none.nearest(q), None);
        // Eleven points: the nearest distance at indices 9 and 6; 6 wins.
        // Then at 10 alone, then tied at 2 and 5 with 10.
        let mut points: Vec<[f64; 4]> = (0..11).map(|i| [10.0 + i as f64, 0.0, 0.0, 0.0]).collect();
        points[9] = [1.0, 0.0, 0.0, 0.0];
        points[6] = [-1.0, 0.0, 0.0, 0.0];
        let mut ex = Examples {
            cameras: [0, 2],
            points,
        };
        assert_eq!(ex.nearest(q), Some([-1.0, 0.0, 0.0, 0.0]));
        ex.points[10] = [0.5, 0.0, 0.0, 0.0];
        assert_eq!(ex.nearest(q), Some([0.5, 0.0, 0.0, 0.0]));
        ex.points[2] = [0.0, 0.5, 0.0, 0.0];
        ex.points[5] = [0.0, 0.0, 0.5, 0.0];
        assert_eq!(ex.nearest(q), Some([0.0, 0.5, 0.0, 0.0]));
        // A target that is not a number: the first point (total_cmp ranks
        // the NaN distances equal).
        assert_eq!(ex.nearest([f64::NAN, 0.0, 0.0, 0.0]), Some(ex.points[0]));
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
            MidTargetSpacing {
                spacing_px: 10.0,
                path_weight: 1.0,
            },
        );
        assert_eq!(*mids.last().unwrap(), goal);
        for m in &mids[..mids.len() - 1] {
            assert!(ex.points.contains(m));
        }
        assert!(mids.len() >= 10);
    }

    #[test]
    fn a_view_is_completed_exactly_where_the_cameras_are_affine() {
        // Camera 3 sees (u1 + u2, v1 - v2): an affine function of the other
        // two, so the completion is exact up to rounding.
        let mut db = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (a, b) = (
                    [i as f64 * 7.0, j as f64 * 5.0],
                    [j as f64 * 3.0, i as f64 * 2.0],
                );
                db.push(TargetView {
                    image: [Some(a), Some(b), Some([a[0] + b[0], a[1] - b[1]])],
                });
            }
        }
        // The point of (i, j) = (4.5, 4.1), between the examples.
        let seen = [Some([31.5, 20.5]), Some([12.3, 9.0]), None];
        let (v, rms) = complete_view(&db, &seen, 100.0).expect("inside the database");
        let c = v[2].unwrap();
        assert!(
            (c[0] - 43.8).abs() < 1e-6 && (c[1] - 11.5).abs() < 1e-6,
            "{c:?}"
        );
        assert!(rms < 1e-6);
        // Outside the examples' reach, or with two cameras missing: none.
        assert!(
            complete_view(&db, &[Some([900.0, 900.0]), Some([0.0, 0.0]), None], 100.0).is_none()
        );
        assert!(complete_view(&db, &[Some([30.0, 20.0]), None, None], 100.0).is_none());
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
                MidTargetSpacing {
                    spacing_px: 10.0,
                    path_weight: w,
                },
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
