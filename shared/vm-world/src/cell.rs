use crate::{Arm, Camera, Scene, Vec3};
use std::convert::Infallible;
use vm_cell::{Cell, Measurement, Sighting, TargetView, MAX_JOINTS, NUM_CAMERAS};

/// The simulated cell: an arm, three cameras and the obstacles, answering
/// the learner's [`Cell`] calls with ground truth.
///
/// The arm settles instantly at the commanded pose, clamped to its joint
/// limits. A marker is seen by a camera when it projects inside the image and
/// the line of sight to it misses every obstacle. The arm's own links do not
/// hide the end-effector marker (it sits at the tip, facing the cameras).
#[derive(Clone)]
pub struct SimCell {
    arm: Arm,
    cameras: [Camera; NUM_CAMERAS],
    scene: Scene,
    moves: u64,
    clamped_moves: u64,
}

impl SimCell {
    /// Assembles the cell.
    pub fn new(arm: Arm, cameras: [Camera; NUM_CAMERAS], scene: Scene) -> Self {
        Self {
            arm,
            cameras,
            scene,
            moves: 0,
            clamped_moves: 0,
        }
    }

    /// The arm.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The cameras, index 0 = camera 1.
    pub fn cameras(&self) -> &[Camera; NUM_CAMERAS] {
        &self.cameras
    }

    /// The obstacles.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Moves commanded so far, and how many of them were clamped.
    pub fn move_counts(&self) -> (u64, u64) {
        (self.moves, self.clamped_moves)
    }

    /// Where each camera sees a world point, with occlusion by obstacles.
    pub fn see_point(&self, p: Vec3) -> [Sighting; NUM_CAMERAS] {
        std::array::from_fn(|c| {
            let cam = &self.cameras[c];
            let uv = cam.project_point(p)?;
            (!self.scene.segment_blocked(cam.position_m(), p)).then_some(uv)
        })
    }

    /// True projection of a point in every camera, ignoring occlusion and the
    /// image border (only points behind a camera give `None`). For metrics.
    pub fn true_projection(&self, p: Vec3) -> [Sighting; NUM_CAMERAS] {
        std::array::from_fn(|c| self.cameras[c].project_point_unbounded(p))
    }

    /// The target as the cameras see it.
    pub fn target_view(&self, p: Vec3) -> TargetView {
        TargetView {
            image: self.see_point(p),
        }
    }

    /// Per-link clearance to the obstacles for a pose (already within limits),
    /// metres. Returns the chain's points too.
    pub fn link_clearances(
        &self,
        theta_rad: &[f64],
        clearance_m: &mut [f64; MAX_JOINTS],
    ) -> [Vec3; MAX_JOINTS + 1] {
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        self.arm.forward_kinematics(theta_rad, &mut pts);
        for (i, j) in self.arm.spec().joints.iter().enumerate() {
            clearance_m[i] = self
                .scene
                .capsule_clearance_m(pts[i], pts[i + 1], j.link_radius_m);
        }
        pts
    }

    /// [`Self::link_clearances`] exact only where it matters for the
    /// smallest: the nearest link's clearance is exact (so the minimum
    /// is), and a link whose cheap lower bound already exceeds it gets that
    /// bound instead of parry's query, as does an obstacle of a link that
    /// is far from it. What a servo tick needs (the minimum, and whether
    /// any link collides) at the cost of about one parry query.
    pub fn link_clearances_bounded(
        &self,
        theta_rad: &[f64],
        clearance_m: &mut [f64; MAX_JOINTS],
    ) -> [Vec3; MAX_JOINTS + 1] {
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        self.arm.forward_kinematics(theta_rad, &mut pts);
        let joints = &self.arm.spec().joints;
        let n = joints.len();
        let obstacles = self.scene.len();
        // Each link's bound: the least of its obstacles' bounds.
        let mut bound = [f64::INFINITY; MAX_JOINTS];
        for (i, j) in joints.iter().enumerate() {
            for k in 0..obstacles {
                let b = self
                    .scene
                    .capsule_obstacle_bound_m(k, pts[i], pts[i + 1], j.link_radius_m);
                bound[i] = bound[i].min(b);
            }
        }
        // Links nearest first; stop once a bound exceeds the least exact
        // clearance found.
        let mut order = [0usize; MAX_JOINTS];
        for (i, o) in order[..n].iter_mut().enumerate() {
            *o = i;
        }
        order[..n].sort_unstable_by(|&x, &y| bound[x].total_cmp(&bound[y]));
        let mut best = f64::INFINITY;
        clearance_m[..n].copy_from_slice(&bound[..n]);
        for &i in &order[..n] {
            if bound[i] >= best {
                break;
            }
            let (a, b, r) = (pts[i], pts[i + 1], joints[i].link_radius_m);
            let mut c = f64::INFINITY;
            for k in 0..obstacles {
                let lb = self.scene.capsule_obstacle_bound_m(k, a, b, r);
                c = c.min(if lb >= best.min(c) {
                    lb
                } else {
                    self.scene.capsule_obstacle_clearance_m(k, a, b, r)
                });
            }
            clearance_m[i] = c;
            best = best.min(c);
        }
        pts
    }

    /// Whether every link of a pose clears the obstacles by at least
    /// `margin_m`: `min_clearance_m(θ) >= margin_m`, the same answer for
    /// less. Each link and obstacle is tested by
    /// [`Scene::capsule_obstacle_clears_m`], and the first pair short of
    /// the margin ends the test.
    pub fn clears_m(&self, theta_rad: &[f64], margin_m: f64) -> bool {
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        self.arm.forward_kinematics(theta_rad, &mut pts);
        self.arm.spec().joints.iter().enumerate().all(|(i, j)| {
            (0..self.scene.len()).all(|k| {
                self.scene.capsule_obstacle_clears_m(
                    k,
                    pts[i],
                    pts[i + 1],
                    j.link_radius_m,
                    margin_m,
                )
            })
        })
    }

    /// Smallest link clearance of a pose, metres (0 = collision).
    pub fn min_clearance_m(&self, theta_rad: &[f64]) -> f64 {
        let mut c = [f64::INFINITY; MAX_JOINTS];
        self.link_clearances(theta_rad, &mut c);
        c[..self.arm.n_joints()]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// Measures the cell at a pose after clamping it to the joint limits,
    /// without counting it as a move.
    pub fn measure(&self, theta_rad: &[f64]) -> Measurement {
        let n = self.arm.n_joints();
        let mut m = Measurement::nothing_seen(n);
        m.joint_rad[..n].copy_from_slice(&theta_rad[..n]);
        self.arm.clamp_to_limits(&mut m.joint_rad[..n]);
        let pts = self.link_clearances(&m.joint_rad[..n], &mut m.clearance_m);
        m.end_effector = self.see_point(pts[n]);
        m
    }
}

impl Cell for SimCell {
    type Error = Infallible;

    fn n_joints(&self) -> usize {
        self.arm.n_joints()
    }

    fn move_to(&mut self, theta_rad: &[f64]) -> Result<Measurement, Infallible> {
        let m = self.measure(theta_rad);
        self.moves += 1;
        let n = self.arm.n_joints();
        if m.joint_rad[..n] != theta_rad[..n] {
            self.clamped_moves += 1;
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ArmSpec, CameraSpec, JointSpec, ObstacleSpec};

    fn cell_with_wall() -> SimCell {
        let arm = Arm::new(ArmSpec {
            base_m: Vec3::ZERO,
            joints: vec![JointSpec {
                axis: Vec3::Z,
                link_m: Vec3::new(0.0, 0.0, 0.1),
                link_radius_m: 0.01,
                limits_rad: [-1.0, 1.0],
            }],
        });
        // Camera 1 on +x looking at the origin, a box between; cameras 2 and
        // 3 see everything.
        let cam = |pos: Vec3, up: Vec3| {
            Camera::new(CameraSpec {
                position_m: pos,
                look_at_m: Vec3::ZERO,
                up,
                focal_px: [500.0, 500.0],
                principal_px: [256.0, 256.0],
                resolution_px: [512, 512],
            })
        };
        let scene = Scene::new(vec![ObstacleSpec {
            center_m: Vec3::new(1.0, 0.0, 0.0),
            half_extents_m: Vec3::new(0.05, 0.1, 0.1),
            yaw_rad: 0.0,
        }]);
        SimCell::new(
            arm,
            [
                cam(Vec3::new(2.0, 0.0, 0.0), Vec3::Z),
                cam(Vec3::new(0.0, 2.0, 0.0), Vec3::Z),
                cam(Vec3::new(0.0, 0.0, 2.0), Vec3::X),
            ],
            scene,
        )
    }

    #[test]
    fn clears_gives_the_answer_of_the_smallest_clearance() {
        use rand::{Rng, SeedableRng};
        // Three links among two boxes, one turned; poses at random, many
        // of them through a box, and margins from negative to wide.
        let link = |axis, z: f64| JointSpec {
            axis,
            link_m: Vec3::new(0.0, 0.0, z),
            link_radius_m: 0.02,
            limits_rad: [-3.0, 3.0],
        };
        let arm = Arm::new(ArmSpec {
            base_m: Vec3::ZERO,
            joints: vec![link(Vec3::Z, 0.3), link(Vec3::Y, 0.3), link(Vec3::Y, 0.25)],
        });
        let base = cell_with_wall();
        let scene = Scene::new(vec![
            ObstacleSpec {
                center_m: Vec3::new(0.35, 0.0, 0.3),
                half_extents_m: Vec3::new(0.05, 0.1, 0.2),
                yaw_rad: 0.0,
            },
            ObstacleSpec {
                center_m: Vec3::new(-0.2, 0.3, 0.4),
                half_extents_m: Vec3::new(0.1, 0.05, 0.1),
                yaw_rad: 0.6,
            },
        ]);
        let cell = SimCell::new(arm, base.cameras.clone(), scene);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let (mut inside, mut near) = (0, 0);
        for _ in 0..3000 {
            let theta: Vec<f64> = (0..3).map(|_| rng.random_range(-3.0..3.0)).collect();
            let min = cell.min_clearance_m(&theta);
            inside += usize::from(min < 0.0);
            near += usize::from((0.0..0.05).contains(&min));
            for margin in [-0.01, 0.0, 1e-9, 0.005, 0.02, 0.1, 0.5] {
                assert_eq!(
                    cell.clears_m(&theta, margin),
                    min >= margin,
                    "{theta:?}, margin {margin}, smallest clearance {min}"
                );
            }
        }
        assert!(
            inside > 100 && near > 100,
            "{inside} through a box, {near} near one"
        );
    }

    #[test]
    fn obstacle_hides_points_behind_it_from_one_camera_only() {
        let cell = cell_with_wall();
        let behind = cell.see_point(Vec3::ZERO);
        assert_eq!(behind[0], None, "camera 1 looks through the box");
        assert!(behind[1].is_some() && behind[2].is_some());
        // Beside the box's shadow camera 1 sees the point again.
        let beside = cell.see_point(Vec3::new(0.0, 0.3, 0.0));
        assert!(beside[0].is_some());
    }

    #[test]
    fn measure_clamps_to_limits_and_reports_the_reached_pose() {
        let mut cell = cell_with_wall();
        let m = cell.move_to(&[2.0]).unwrap();
        assert_eq!(m.joint_rad[0], 1.0);
        assert_eq!(cell.move_counts(), (1, 1));
        assert_eq!(m.n_links, 1);
        assert!(m.clearance_m[0] > 0.5);
    }
}
