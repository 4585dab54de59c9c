//! The band renderer draws, bit for bit, what a full render draws: on long
//! random paths through several cells, with slow motion and jumps (as while
//! learning), goals that come, go and move, buffers reused in any order and
//! renderers restarted over buffers that hold an old frame.

use vm_msgs::{pixel, FrameTruth};
use vm_render::{BandRenderer, Renderer};
use vm_world::{Arm, Camera, Scene, Vec3};

const SIDE: usize = 512;

/// xorshift64: deterministic and dependency-free.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() * n as f64) as usize % n
    }
}

fn same_truth(a: &FrameTruth, b: &FrameTruth) -> bool {
    let bits = |t: &FrameTruth| {
        [
            t.end_effector_uv_px[0].to_bits(),
            t.end_effector_uv_px[1].to_bits(),
            t.target_uv_px[0].to_bits(),
            t.target_uv_px[1].to_bits(),
            t.end_effector_whole as u64,
            t.target_whole as u64,
        ]
    };
    bits(a) == bits(b)
}

fn first_difference(a: &[u8], b: &[u8]) -> Option<(usize, usize, u8, u8)> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .map(|i| (i % SIDE, i / SIDE, a[i], b[i]))
}

/// Runs `frames` frames of a random path on camera `k` of `cell` and
/// checks each against a full render. Returns how many frames had both
/// markers on screen, and of every tenth frame how many showed the arm
/// beside an obstacle (so the test shows it covered those cases).
fn check(cell: &str, k: usize, seed: u64, frames: usize) -> (usize, usize) {
    let cfg = vm_sim::Config::load(cell).expect("config");
    let arm = Arm::new(cfg.arm.clone());
    let scene = Scene::new(cfg.obstacles.clone());
    let n = cfg.arm.joints.len();
    let make = || {
        Renderer::new(
            Camera::new(cfg.cameras[k].clone()),
            arm.clone(),
            &scene,
            cfg.group.marker_radius_m,
        )
    };
    let full = make();
    let mut band = BandRenderer::new(make(), 3);
    let mut rng = Rng(seed);
    // Five buffers for a renderer that remembers three: some are drawn
    // whole again after being forgotten.
    let mut buffers: Vec<Vec<u8>> = (0..5).map(|_| vec![0u8; SIDE * SIDE]).collect();
    let mut expect = vec![0u8; SIDE * SIDE];
    let lim = &cfg.arm.joints;
    let mut theta: Vec<f64> = lim
        .iter()
        .map(|j| 0.5 * (j.limits_rad[0] + j.limits_rad[1]))
        .collect();
    let obstacle = scene.obstacles()[0].center_m;
    let mut goal = None;
    let (mut with_goal, mut both) = (0, 0);
    for i in 0..frames {
        // Mostly small steps, now and then a jump anywhere (learning moves
        // between random poses), now and then a renderer restart.
        match rng.below(25) {
            0 => {
                for (t, j) in theta.iter_mut().zip(lim) {
                    *t = j.limits_rad[0] + rng.next() * (j.limits_rad[1] - j.limits_rad[0]);
                }
            }
            1 => band = BandRenderer::new(make(), 3),
            _ => {
                for (t, j) in theta.iter_mut().zip(lim) {
                    *t = (*t + 0.02 * (rng.next() - 0.5)).clamp(j.limits_rad[0], j.limits_rad[1]);
                }
            }
        }
        // The goal: gone, near the obstacle, near the end effector, or
        // anywhere in reach; it changes every 30 frames on average.
        if rng.below(30) == 0 {
            goal = match rng.below(4) {
                0 => None,
                1 => Some(
                    obstacle
                        + Vec3::new(rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5) * 0.3,
                ),
                2 => Some(arm.end_effector(&theta[..n]) + Vec3::new(0.01, -0.01, 0.005)),
                _ => Some(Vec3::new(
                    0.2 + 0.4 * rng.next(),
                    -0.3 + 0.6 * rng.next(),
                    0.4 * rng.next(),
                )),
            };
        }
        let b = rng.below(buffers.len());
        let got = band.render(&theta, goal, &mut buffers[b]);
        let want = full.render(&theta, goal, &mut expect);
        if let Some((x, y, g, w)) = first_difference(&buffers[b], &expect) {
            panic!("{cell} camera {}: frame {i} (buffer {b}) differs at ({x}, {y}): {g} drawn, {w} expected", k + 1);
        }
        assert!(
            same_truth(&got, &want),
            "{cell} camera {}: frame {i}: truth {got:?} against {want:?}",
            k + 1
        );
        with_goal +=
            (want.target_uv_px[0].is_finite() && want.end_effector_uv_px[0].is_finite()) as usize;
        // Every tenth frame: does the arm meet an obstacle in the image?
        if i % 10 == 0 {
            let meets = expect.windows(2).any(|w| {
                (w[0] == pixel::ARM && w[1] == pixel::OBSTACLE)
                    || (w[0] == pixel::OBSTACLE && w[1] == pixel::ARM)
            });
            both += meets as usize;
        }
    }
    (with_goal, both)
}

#[test]
fn band_frames_are_bit_identical_to_full_renders_on_every_camera_and_cell() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/");
    for (cell, seed) in [
        ("default.toml", 1),
        ("cells/five-joint.toml", 2),
        ("cells/two-obstacles.toml", 3),
        ("cells/moved-cameras.toml", 4),
    ] {
        let mut meets_all = 0;
        for k in 0..3 {
            let (with_goal, meets) = check(&format!("{root}{cell}"), k, seed * 10 + k as u64, 3000);
            eprintln!("{cell} camera {}: both markers in {with_goal} frames, the arm beside an obstacle in {meets} of 300", k + 1);
            assert!(
                with_goal > 300,
                "{cell} camera {}: the markers were seldom on screen",
                k + 1
            );
            meets_all += meets;
        }
        assert!(
            meets_all >= 10,
            "{cell}: the arm met an obstacle in {meets_all} sampled frames"
        );
    }
}
