use crate::{Real, Vec3};
use parry3d_f64::math::{Pose, Rot3};
use parry3d_f64::query::{self, Ray, RayCast};
use parry3d_f64::shape::{Capsule, Cuboid};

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
        let capsule = Capsule::new(a, b, radius_m);
        let id = Pose::identity();
        self.shapes
            .iter()
            .map(|(pose, cuboid)| {
                let d = query::distance(&id, &capsule, pose, cuboid)
                    .map(|d| d.distance)
                    .unwrap_or(0.0);
                if d > 0.0 {
                    return d;
                }
                // Penetrating (or touching): the contact query's depth.
                query::contact(&id, &capsule, pose, cuboid, 0.0)
                    .ok()
                    .flatten()
                    .map_or(0.0, |c| c.dist.min(0.0))
            })
            .fold(Real::INFINITY, Real::min)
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
    use super::*;

    fn unit_box_at_origin() -> Scene {
        Scene::new(vec![ObstacleSpec {
            center_m: Vec3::ZERO,
            half_extents_m: Vec3::splat(0.5),
            yaw_rad: 0.0,
        }])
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
