use crate::{Real, Vec3};
use parry3d_f64::math::{Pose, Rot3};
use parry3d_f64::query::epa::EPA;
use parry3d_f64::query::gjk::{self, CsoPoint, GJKResult, VoronoiSimplex};
use parry3d_f64::query::{self, Ray, RayCast};
use parry3d_f64::shape::SupportMap;
use parry3d_f64::shape::{Capsule, Cuboid};
use std::cell::RefCell;

/// An obstacle: a box, possibly turned about the vertical.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleSpec {
    /// Centre of the box, world metres.
    pub center_m: Vec3,
    /// Half the box's size along its own axes, metres.
    pub half_extents_m: Vec3,
    /// Rotation about world z, radians.
    pub yaw_rad: f64,
}

/// The obstacles of the cell, as parry shapes, with the ground-truth queries
/// the simulator needs: link clearance, collision and line-of-sight.
#[derive(Clone)]
pub struct Scene {
    specs: Vec<ObstacleSpec>,
    shapes: Vec<(Pose, Cuboid)>,
}

thread_local! {
    /// The expanding-polytope workspace of this thread's penetration
    /// queries, kept between calls: `query::contact` makes a new one (and
    /// allocates) on every penetrating call, and the servo makes one such
    /// call per link and tick while a link is inside an obstacle.
    static EPA_WORKSPACE: RefCell<EPA> = RefCell::new(EPA::new());
}

/// The signed distance of parry's contact query between two support-mapped
/// shapes (`query::contact` with prediction 0, which takes this path for a
/// capsule and a cuboid), with this thread's reused EPA workspace: the same
/// GJK, then the same EPA, so the same numbers, without an allocation once
/// the workspace has grown. `None` where the query finds no contact.
fn penetration_dist<G1: SupportMap, G2: SupportMap>(
    pos12: &Pose,
    g1: &G1,
    g2: &G2,
) -> Option<Real> {
    let dir = pos12.translation.try_normalize().unwrap_or(Vec3::X);
    let mut simplex = VoronoiSimplex::new();
    simplex.reset(CsoPoint::from_shapes(pos12, g1, g2, dir));
    let closest = match gjk::closest_points(pos12, g1, g2, 0.0, true, &mut simplex) {
        GJKResult::Intersection => {
            EPA_WORKSPACE.with(|epa| epa.borrow_mut().closest_points(pos12, g1, g2, &simplex))
        }
        GJKResult::ClosestPoints(p1, p2, n) => Some((p1, p2, n)),
        _ => None,
    };
    closest.map(|(p1, p2, n)| (p2 - p1).dot(n))
}

/// Rays stop this short of their end point (metres), so a point lying on an
/// obstacle's surface does not hide itself.
const RAY_END_SLACK_M: Real = 1e-6;

impl Scene {
    /// Builds the scene from validated obstacle specs.
    pub fn new(specs: Vec<ObstacleSpec>) -> Self {
        let shapes = specs
            .iter()
            .map(|o| {
                let pose = Pose::from_parts(o.center_m, Rot3::from_rotation_z(o.yaw_rad));
                (pose, Cuboid::new(o.half_extents_m))
            })
            .collect();
        Self { specs, shapes }
    }

    /// The obstacle specs.
    pub fn obstacles(&self) -> &[ObstacleSpec] {
        &self.specs
    }

    /// The eight corners of obstacle `i`, world metres.
    pub fn obstacle_corners(&self, i: usize) -> [Vec3; 8] {
        let (pose, c) = &self.shapes[i];
        let h = c.half_extents;
        let mut out = [Vec3::ZERO; 8];
        for (k, o) in out.iter_mut().enumerate() {
            let s = Vec3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            );
            *o = pose.transform_point(s);
        }
        out
    }

    /// Signed clearance of a capsule (segment `a`–`b`, radius `r`) to the
    /// nearest obstacle, metres: the gap when apart, minus the penetration
    /// depth when overlapping (so a pose inside an obstacle still has a
    /// direction out of it), infinity when the scene is empty.
    pub fn capsule_clearance_m(&self, a: Vec3, b: Vec3, radius_m: Real) -> Real {
        (0..self.shapes.len())
            .map(|k| self.capsule_obstacle_clearance_m(k, a, b, radius_m))
            .fold(Real::INFINITY, Real::min)
    }

    /// [`Self::capsule_clearance_m`] against obstacle `k` alone.
    pub fn capsule_obstacle_clearance_m(&self, k: usize, a: Vec3, b: Vec3, radius_m: Real) -> Real {
        let d = self.capsule_obstacle_gap_m(k, a, b, radius_m);
        if d > 0.0 {
            return d;
        }
        // Penetrating (or touching): the contact query's depth.
        let (pose, cuboid) = &self.shapes[k];
        let capsule = Capsule::new(a, b, radius_m);
        penetration_dist(&Pose::identity().inv_mul(pose), &capsule, cuboid)
            .map_or(0.0, |d| d.min(0.0))
    }

    /// parry's distance from the capsule to obstacle `k`: the gap when they
    /// are apart, 0 when they touch or overlap.
    fn capsule_obstacle_gap_m(&self, k: usize, a: Vec3, b: Vec3, radius_m: Real) -> Real {
        let (pose, cuboid) = &self.shapes[k];
        let capsule = Capsule::new(a, b, radius_m);
        query::distance(&Pose::identity(), &capsule, pose, cuboid)
            .map(|d| d.distance)
            .unwrap_or(0.0)
    }

    /// `capsule_obstacle_clearance_m(k, a, b, r) >= margin_m`, the same
    /// answer for less: no query where [`Self::capsule_obstacle_bound_m`]
    /// already reaches the margin, and no penetration depth where the
    /// margin is positive (an overlap's clearance is at most 0).
    pub fn capsule_obstacle_clears_m(
        &self,
        k: usize,
        a: Vec3,
        b: Vec3,
        radius_m: Real,
        margin_m: Real,
    ) -> bool {
        if self.capsule_obstacle_bound_m(k, a, b, radius_m) >= margin_m {
            return true;
        }
        if margin_m > 0.0 {
            let d = self.capsule_obstacle_gap_m(k, a, b, radius_m);
            return d > 0.0 && d >= margin_m;
        }
        self.capsule_obstacle_clearance_m(k, a, b, radius_m) >= margin_m
    }

    /// The number of obstacles.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// Whether the cell has no obstacle.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// A lower bound on [`Self::capsule_obstacle_clearance_m`], from a few
    /// dozen flops: the gap between the segment's bounding box in the
    /// obstacle's frame and the obstacle, less the radius (the segment is
    /// outside the box, so a capsule overlapping it goes in by at most its
    /// radius). Minus infinity where the boxes overlap: the segment may be
    /// inside.
    #[inline]
    pub fn capsule_obstacle_bound_m(&self, k: usize, a: Vec3, b: Vec3, radius_m: Real) -> Real {
        let (pose, cuboid) = &self.shapes[k];
        let (la, lb) = (
            pose.inverse_transform_point(a),
            pose.inverse_transform_point(b),
        );
        let (lo, hi) = (la.min(lb), la.max(lb));
        let h = cuboid.half_extents;
        // Per axis, the gap between [lo, hi] and [-h, h].
        let gap = (lo - h).max(-h - hi);
        if gap.max_element() <= 0.0 {
            return Real::NEG_INFINITY;
        }
        let d = gap.max(Vec3::ZERO).length() - radius_m;
        // The bound is compared with exact distances that GJK finds to
        // about a nanometre: leave room for that.
        d - 1e-6
    }

    /// Runs the penetrating branch of [`Self::capsule_clearance_m`] on
    /// capsules through each obstacle, so that the calling thread's contact
    /// workspace has grown before a cycle loop needs it.
    pub fn warm_up(&self) {
        for (pose, c) in &self.shapes {
            let h = c.half_extents;
            for axis in [Vec3::X * h.x, Vec3::Y * h.y, Vec3::Z * h.z] {
                for k in 1..=4 {
                    let f = 0.25 * k as Real;
                    let a = pose.transform_point(-axis * f);
                    let b = pose.transform_point(axis * f);
                    std::hint::black_box(self.capsule_clearance_m(a, b, 0.02 * f));
                }
            }
        }
    }

    /// Shortest distance from a point to any obstacle, metres.
    pub fn point_clearance_m(&self, p: Vec3) -> Real {
        self.capsule_clearance_m(p, p, 0.0)
    }

    /// Whether the straight segment from `from` to `to` passes through an
    /// obstacle (the end point itself excluded).
    pub fn segment_blocked(&self, from: Vec3, to: Vec3) -> bool {
        let d = to - from;
        let len = d.length();
        if len <= RAY_END_SLACK_M {
            return false;
        }
        let ray = Ray::new(from, d / len);
        let max_toi = len - RAY_END_SLACK_M;
        self.shapes
            .iter()
            .any(|(pose, cuboid)| cuboid.cast_ray(pose, &ray, max_toi, true).is_some())
    }

    /// Ray-casts from `origin` along unit `dir`; the nearest hit distance.
    pub fn cast_ray_m(&self, origin: Vec3, dir: Vec3, max_m: Real) -> Option<Real> {
        let ray = Ray::new(origin, dir);
        self.shapes
            .iter()
            .filter_map(|(pose, cuboid)| cuboid.cast_ray(pose, &ray, max_m, true))
            .reduce(Real::min)
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn the_reused_contact_workspace_gives_parrys_numbers_exactly() {
        use rand::{Rng, SeedableRng};
        let pose = Pose::from_parts(Vec3::new(0.4, 0.0, 0.1), Rot3::from_rotation_z(0.3));
        let cuboid = Cuboid::new(Vec3::new(0.05, 0.08, 0.2));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let mut penetrating = 0;
        for _ in 0..5000 {
            let mut p = || {
                Vec3::new(
                    rng.random_range(0.25..0.55),
                    rng.random_range(-0.15..0.15),
                    rng.random_range(-0.15..0.35),
                )
            };
            let (a, b) = (p(), p());
            let capsule = Capsule::new(a, b, 0.02);
            let id = Pose::identity();
            let parry = query::contact(&id, &capsule, &pose, &cuboid, 0.0)
                .unwrap()
                .map(|c| c.dist);
            let ours = penetration_dist(&id.inv_mul(&pose), &capsule, &cuboid);
            assert_eq!(ours.map(f64::to_bits), parry.map(f64::to_bits), "{a} {b}");
            penetrating += usize::from(parry.is_some_and(|d| d < 0.0));
        }
        assert!(penetrating > 500, "{penetrating}");
    }

    use super::*;

    fn unit_box_at_origin() -> Scene {
        Scene::new(vec![ObstacleSpec {
            center_m: Vec3::ZERO,
            half_extents_m: Vec3::splat(0.5),
            yaw_rad: 0.0,
        }])
    }

    /// The cheap bound never exceeds parry's clearance, apart or inside.
    #[test]
    fn the_bound_is_below_the_clearance() {
        use rand::{Rng, SeedableRng};
        let s = Scene::new(vec![ObstacleSpec {
            center_m: Vec3::new(0.4, 0.0, 0.1),
            half_extents_m: Vec3::new(0.05, 0.08, 0.2),
            yaw_rad: 0.3,
        }]);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let (mut inside, mut tight) = (0, 0);
        for _ in 0..20000 {
            let mut p = || {
                Vec3::new(
                    rng.random_range(0.1..0.7),
                    rng.random_range(-0.3..0.3),
                    rng.random_range(-0.2..0.4),
                )
            };
            let (a, b, r) = (p(), p(), rng.random_range(0.0..0.05));
            let exact = s.capsule_obstacle_clearance_m(0, a, b, r);
            let bound = s.capsule_obstacle_bound_m(0, a, b, r);
            assert!(bound <= exact, "{a} {b} {r}: bound {bound} above {exact}");
            inside += usize::from(exact < 0.0);
            tight += usize::from(bound.is_finite() && exact - bound < 0.01);
        }
        assert!(
            inside > 1000 && tight > 1000,
            "{inside} inside, {tight} within 1 cm"
        );
    }

    #[test]
    fn capsule_clearance_is_gap_minus_radius() {
        let s = unit_box_at_origin();
        let d = s.capsule_clearance_m(Vec3::new(1.5, -1.0, 0.0), Vec3::new(1.5, 1.0, 0.0), 0.25);
        assert!((d - 0.75).abs() < 1e-6, "{d}"); // GJK converges to ~1 nm
                                                 // Overlapping by 0.1 m: the clearance is minus the penetration depth.
        let d = s.capsule_clearance_m(Vec3::new(0.6, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0), 0.2);
        assert!((d + 0.1).abs() < 1e-6, "{d}");
    }

    #[test]
    fn segment_through_box_is_blocked_and_beside_it_is_not() {
        let s = unit_box_at_origin();
        assert!(s.segment_blocked(Vec3::new(-2.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0)));
        assert!(!s.segment_blocked(Vec3::new(-2.0, 0.6, 0.0), Vec3::new(2.0, 0.6, 0.0)));
        // A point on the surface is not hidden by its own box.
        assert!(!s.segment_blocked(Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.5, 0.0, 0.0)));
    }

    #[test]
    fn yawed_box_corners_are_rotated() {
        let s = Scene::new(vec![ObstacleSpec {
            center_m: Vec3::ZERO,
            half_extents_m: Vec3::new(1.0, 0.0, 0.0),
            yaw_rad: std::f64::consts::FRAC_PI_2,
        }]);
        let c = s.obstacle_corners(0);
        assert!(
            (c[0] - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-12,
            "{:?}",
            c[0]
        );
    }
}
