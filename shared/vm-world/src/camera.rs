use crate::{Mat3, Vec3};

/// A pinhole camera: where it is, where it looks, and its intrinsics.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    /// Centre of projection in world coordinates, metres.
    pub position_m: Vec3,
    /// A world point on the optical axis, metres.
    pub look_at_m: Vec3,
    /// World direction that appears as "up" (towards v = 0) in the image.
    pub up: Vec3,
    /// Focal lengths `[fx, fy]` in pixels.
    pub focal_px: [f64; 2],
    /// Principal point `[cx, cy]` in pixels.
    pub principal_px: [f64; 2],
    /// Image size `[width, height]` in pixels.
    pub resolution_px: [u32; 2],
}

/// A pinhole camera ready to project points.
///
/// Camera frame: x to the image's right, y down the image, z along the
/// optical axis. Pixel `(u, v)` has its origin at the top-left corner of the
/// top-left pixel, so the pixel with index `(i, j)` covers `[i, i+1) × [j, j+1)`.
#[derive(Clone, Debug)]
pub struct Camera {
    spec: CameraSpec,
    /// Rows are the camera axes expressed in world coordinates.
    camera_from_world: Mat3,
}

/// Points closer to the centre of projection than this (metres, along the
/// optical axis) do not project.
const NEAR_M: f64 = 1e-3;

impl Camera {
    /// Builds the camera. The spec must be validated: `look_at` differs from
    /// `position` and `up` is not parallel to the viewing direction.
    pub fn new(spec: CameraSpec) -> Self {
        let forward = (spec.look_at_m - spec.position_m).normalize();
        let right = forward.cross(spec.up).normalize();
        let down = forward.cross(right);
        let camera_from_world = Mat3::from_cols(right, down, forward).transpose();
        Self {
            spec,
            camera_from_world,
        }
    }

    /// The spec this camera was built from.
    pub fn spec(&self) -> &CameraSpec {
        &self.spec
    }

    /// Image width and height in pixels.
    pub fn resolution_px(&self) -> [u32; 2] {
        self.spec.resolution_px
    }

    /// The point in camera coordinates, metres.
    pub fn to_camera_frame(&self, p_world: Vec3) -> Vec3 {
        self.camera_from_world * (p_world - self.spec.position_m)
    }

    /// Projects a world point to pixel coordinates, whether or not it falls
    /// inside the image; `None` if it is behind (or on) the camera.
    pub fn project_point_unbounded(&self, p_world: Vec3) -> Option<[f64; 2]> {
        let pc = self.to_camera_frame(p_world);
        if pc.z <= NEAR_M {
            return None;
        }
        Some([
            self.spec.focal_px[0] * pc.x / pc.z + self.spec.principal_px[0],
            self.spec.focal_px[1] * pc.y / pc.z + self.spec.principal_px[1],
        ])
    }

    /// Projects a world point to pixel coordinates; `None` if it is behind the
    /// camera or outside the image.
    pub fn project_point(&self, p_world: Vec3) -> Option<[f64; 2]> {
        let uv = self.project_point_unbounded(p_world)?;
        let [w, h] = self.spec.resolution_px;
        let inside = uv[0] >= 0.0 && uv[0] < w as f64 && uv[1] >= 0.0 && uv[1] < h as f64;
        inside.then_some(uv)
    }

    /// Depth of a point along the optical axis, metres (negative behind).
    pub fn depth_m(&self, p_world: Vec3) -> f64 {
        self.to_camera_frame(p_world).z
    }

    /// Centre of projection, world metres.
    pub fn position_m(&self) -> Vec3 {
        self.spec.position_m
    }

    /// The viewing ray through image point `(u, v)`: a world direction `d`
    /// scaled so that its depth along the optical axis is 1 (a point at
    /// depth z on the ray is `position + z·d`).
    pub fn pixel_ray(&self, u: f64, v: f64) -> Vec3 {
        let c = Vec3::new(
            (u - self.spec.principal_px[0]) / self.spec.focal_px[0],
            (v - self.spec.principal_px[1]) / self.spec.focal_px[1],
            1.0,
        );
        self.camera_from_world.transpose() * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_rays_project_back_to_their_pixel() {
        let cam = Camera::new(CameraSpec {
            position_m: Vec3::new(1.5, -0.7, 0.3),
            look_at_m: Vec3::new(0.5, 0.0, 0.2),
            up: Vec3::Z,
            focal_px: [1300.0, 1250.0],
            principal_px: [256.0, 250.0],
            resolution_px: [512, 512],
        });
        for (u, v) in [(10.5, 20.25), (256.0, 250.0), (500.0, 3.0)] {
            let p = cam.position_m() + cam.pixel_ray(u, v) * 1.7;
            let uv = cam.project_point(p).unwrap();
            assert!(
                (uv[0] - u).abs() < 1e-9 && (uv[1] - v).abs() < 1e-9,
                "{uv:?}"
            );
            assert!((cam.depth_m(p) - 1.7).abs() < 1e-12);
        }
    }

    fn top_camera() -> Camera {
        // Two metres above the origin, looking straight down, image-up = +x.
        Camera::new(CameraSpec {
            position_m: Vec3::new(0.0, 0.0, 2.0),
            look_at_m: Vec3::ZERO,
            up: Vec3::X,
            focal_px: [500.0, 400.0],
            principal_px: [256.0, 250.0],
            resolution_px: [512, 512],
        })
    }

    #[test]
    fn point_on_axis_projects_to_principal_point() {
        let cam = top_camera();
        let uv = cam.project_point(Vec3::ZERO).unwrap();
        assert!((uv[0] - 256.0).abs() < 1e-12 && (uv[1] - 250.0).abs() < 1e-12);
    }

    #[test]
    fn projection_matches_hand_computed_pinhole() {
        let cam = top_camera();
        // Image-up is +x, so +x goes to smaller v; right of the image is -y.
        // (0.2, 0.1, 0) is 2 m deep: u = 256 + 500 * (-0.1) / 2, v = 250 + 400 * (-0.2) / 2.
        let uv = cam.project_point(Vec3::new(0.2, 0.1, 0.0)).unwrap();
        assert!((uv[0] - 231.0).abs() < 1e-9, "{uv:?}");
        assert!((uv[1] - 210.0).abs() < 1e-9, "{uv:?}");
        // Half the depth doubles the offset from the principal point.
        let uv = cam.project_point(Vec3::new(0.2, 0.1, 1.0)).unwrap();
        assert!(
            (uv[0] - 206.0).abs() < 1e-9 && (uv[1] - 170.0).abs() < 1e-9,
            "{uv:?}"
        );
    }

    #[test]
    fn points_behind_or_outside_do_not_project() {
        let cam = top_camera();
        assert_eq!(cam.project_point(Vec3::new(0.0, 0.0, 3.0)), None);
        assert_eq!(cam.project_point(Vec3::new(5.0, 0.0, 0.0)), None);
        assert!(cam
            .project_point_unbounded(Vec3::new(5.0, 0.0, 0.0))
            .is_some());
    }
}
