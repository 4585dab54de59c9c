use crate::{Mat3, Vec3};
use vm_cell::MAX_JOINTS;

/// One revolute joint and the rigid link that follows it.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    /// Rotation axis in the frame of the previous link (unit vector).
    pub axis: Vec3,
    /// The link from this joint to the next one (or to the end effector),
    /// in this joint's rotated frame, metres.
    pub link_m: Vec3,
    /// Radius of the capsule that models the link, metres.
    pub link_radius_m: f64,
    /// Joint limits `[min, max]`, radians.
    pub limits_rad: [f64; 2],
}

/// A serial chain of revolute joints starting at a fixed base point.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmSpec {
    /// World position of the first joint, metres.
    pub base_m: Vec3,
    /// The joints from base to tip; at most [`MAX_JOINTS`].
    pub joints: Vec<JointSpec>,
}

/// Forward kinematics of an [`ArmSpec`].
#[derive(Clone, Debug)]
pub struct Arm {
    spec: ArmSpec,
}

impl Arm {
    /// Wraps a validated spec. Panics only if it has more than [`MAX_JOINTS`]
    /// joints, which the config loader rejects first.
    pub fn new(spec: ArmSpec) -> Self {
        assert!(spec.joints.len() <= MAX_JOINTS, "arm has too many joints");
        Self { spec }
    }

    /// The spec this arm was built from.
    pub fn spec(&self) -> &ArmSpec {
        &self.spec
    }

    /// Number of joints (and of links).
    pub fn n_joints(&self) -> usize {
        self.spec.joints.len()
    }

    /// Clamps `theta_rad` into the joint limits in place; returns whether any
    /// joint was clamped.
    pub fn clamp_to_limits(&self, theta_rad: &mut [f64]) -> bool {
        let mut clamped = false;
        for (t, j) in theta_rad.iter_mut().zip(&self.spec.joints) {
            let c = t.clamp(j.limits_rad[0], j.limits_rad[1]);
            clamped |= c != *t;
            *t = c;
        }
        clamped
    }

    /// A copy of `theta_rad` clamped into the joint limits (entries past the
    /// joint count are 0).
    pub fn clamped(&self, theta_rad: &[f64]) -> [f64; MAX_JOINTS] {
        let n = self.n_joints();
        let mut t = [0.0; MAX_JOINTS];
        t[..n].copy_from_slice(&theta_rad[..n]);
        self.clamp_to_limits(&mut t[..n]);
        t
    }

    /// Computes the chain's points: `points[0]` is the base, `points[i + 1]`
    /// the end of link `i`, and `points[n]` the end effector, all in world
    /// metres. Entries past `n` are left untouched.
    pub fn forward_kinematics(&self, theta_rad: &[f64], points: &mut [Vec3; MAX_JOINTS + 1]) {
        let mut rot = Mat3::IDENTITY;
        let mut p = self.spec.base_m;
        points[0] = p;
        for (i, j) in self.spec.joints.iter().enumerate() {
            rot *= Mat3::from_axis_angle(j.axis, theta_rad[i]);
            p += rot * j.link_m;
            points[i + 1] = p;
        }
    }

    /// The end effector's world position, metres.
    pub fn end_effector(&self, theta_rad: &[f64]) -> Vec3 {
        let mut pts = [Vec3::ZERO; MAX_JOINTS + 1];
        self.forward_kinematics(theta_rad, &mut pts);
        pts[self.n_joints()]
    }

    /// The positional Jacobian of the end effector, `d p_ee / d theta`
    /// (3 × n, column per joint), written into `cols`. For a revolute joint
    /// with world axis `a` at point `p_i` the column is `a × (p_ee - p_i)`.
    ///
    /// Returns the end effector's position, bit for bit
    /// [`Self::end_effector`]'s (the same products in the same order), so
    /// that a solver needing both pays for one pass of the chain.
    pub fn position_jacobian(&self, theta_rad: &[f64], cols: &mut [Vec3; MAX_JOINTS]) -> Vec3 {
        let mut rot = Mat3::IDENTITY;
        let mut p = self.spec.base_m;
        let mut axes = [Vec3::ZERO; MAX_JOINTS];
        let mut origins = [Vec3::ZERO; MAX_JOINTS];
        for (i, j) in self.spec.joints.iter().enumerate() {
            rot *= Mat3::from_axis_angle(j.axis, theta_rad[i]);
            axes[i] = rot * j.axis;
            origins[i] = p;
            p += rot * j.link_m;
        }
        for i in 0..self.n_joints() {
            cols[i] = axes[i].cross(p - origins[i]);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn planar_two_link() -> Arm {
        Arm::new(ArmSpec {
            base_m: Vec3::new(0.0, 0.0, 0.5),
            joints: vec![
                JointSpec {
                    axis: Vec3::Z,
                    link_m: Vec3::ZERO,
                    link_radius_m: 0.01,
                    limits_rad: [-3.0, 3.0],
                },
                JointSpec {
                    axis: Vec3::Y,
                    link_m: Vec3::new(0.0, 0.0, 1.0),
                    link_radius_m: 0.01,
                    limits_rad: [-3.0, 3.0],
                },
                JointSpec {
                    axis: Vec3::Y,
                    link_m: Vec3::new(0.0, 0.0, 0.5),
                    link_radius_m: 0.01,
                    limits_rad: [-3.0, 3.0],
                },
            ],
        })
    }

    #[test]
    fn forward_kinematics_matches_hand_computed_poses() {
        let arm = planar_two_link();
        // All zero: straight up from the base.
        let p = arm.end_effector(&[0.0, 0.0, 0.0]);
        assert!((p - Vec3::new(0.0, 0.0, 2.0)).length() < 1e-12);
        // Shoulder pitched 90°: a positive turn about +y takes +z to +x.
        let p = arm.end_effector(&[0.0, FRAC_PI_2, 0.0]);
        assert!((p - Vec3::new(1.5, 0.0, 0.5)).length() < 1e-12);
        // Elbow folded back 90° from there: the forearm points down (-z).
        let p = arm.end_effector(&[0.0, FRAC_PI_2, FRAC_PI_2]);
        assert!((p - Vec3::new(1.0, 0.0, 0.0)).length() < 1e-12);
        // Base yaw 90° turns the whole arm from +x to +y.
        let p = arm.end_effector(&[FRAC_PI_2, FRAC_PI_2, 0.0]);
        assert!((p - Vec3::new(0.0, 1.5, 0.5)).length() < 1e-12);
    }

    #[test]
    fn position_jacobian_matches_finite_differences() {
        let arm = planar_two_link();
        let theta = [0.3, 0.7, -0.4];
        let mut cols = [Vec3::ZERO; MAX_JOINTS];
        let ee = arm.position_jacobian(&theta, &mut cols);
        assert_eq!(
            ee.to_array().map(f64::to_bits),
            arm.end_effector(&theta).to_array().map(f64::to_bits)
        );
        for i in 0..3 {
            let h = 1e-6;
            let mut tp = theta;
            tp[i] += h;
            let mut tm = theta;
            tm[i] -= h;
            let fd = (arm.end_effector(&tp) - arm.end_effector(&tm)) / (2.0 * h);
            assert!(
                (fd - cols[i]).length() < 1e-8,
                "joint {i}: {fd:?} vs {:?}",
                cols[i]
            );
        }
    }

    #[test]
    fn clamp_reports_and_limits() {
        let arm = planar_two_link();
        let mut t = [0.0, 5.0, -5.0];
        assert!(arm.clamp_to_limits(&mut t));
        assert_eq!(t, [0.0, 3.0, -3.0]);
        assert!(!arm.clamp_to_limits(&mut t));
        assert_eq!(arm.clamped(&[0.0, 5.0, -1.0])[..3], [0.0, 3.0, -1.0]);
    }
}
