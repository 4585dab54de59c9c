//! Eq. (28)–(30): bilinear interpolation and steepest descent.

use crate::Potential;

/// A planned path in pixel coordinates, start first.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    /// The points, px; consecutive points are one step apart.
    pub points: Vec<[f64; 2]>,
    /// Length, px.
    pub length_px: f64,
}

/// Why the descent failed. It never loops forever: every failure is one of
/// these.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    /// The start is outside the image or in an obstacle.
    #[error("start ({x:.1}, {y:.1}) px is outside the image or inside an obstacle")]
    StartBlocked {
        /// Start u, px.
        x: f64,
        /// Start v, px.
        y: f64,
    },
    /// The potential is flat where the path stands (no connection to the
    /// goal, or not solved finely enough there).
    #[error("the potential is flat at ({x:.1}, {y:.1}) px: no way to the goal from here")]
    Flat {
        /// u, px.
        x: f64,
        /// v, px.
        y: f64,
    },
    /// The path stopped making progress (a saddle or a numerical loop).
    #[error("the descent stalled at ({x:.1}, {y:.1}) px after {steps} steps")]
    Stalled {
        /// u, px.
        x: f64,
        /// v, px.
        y: f64,
        /// Steps taken.
        steps: usize,
    },
    /// The step limit was reached.
    #[error("no path to the goal within {0} steps")]
    TooLong(usize),
    /// The path entered an obstacle cell (a step too large for the margin).
    #[error("the path entered an obstacle at ({x:.1}, {y:.1}) px; use a smaller step")]
    HitObstacle {
        /// u, px.
        x: f64,
        /// v, px.
        y: f64,
    },
}

impl Potential {
    /// Eq. (28): ψ at a pixel position by bilinear interpolation between the
    /// four nearest cell centres, and its gradient (per px).
    pub fn sample(&self, p: [f64; 2]) -> (f64, [f64; 2]) {
        let gx = (p[0] - 0.5).clamp(0.0, (self.width - 1) as f64);
        let gy = (p[1] - 0.5).clamp(0.0, (self.height - 1) as f64);
        let i = (gx.floor() as usize).min(self.width.saturating_sub(2));
        let j = (gy.floor() as usize).min(self.height.saturating_sub(2));
        let (fx, fy) = (gx - i as f64, gy - j as f64);
        let (a, b) = (self.at(i, j), self.at(i + 1, j));
        let (c, d) = (self.at(i, j + 1), self.at(i + 1, j + 1));
        let v =
            a * (1.0 - fx) * (1.0 - fy) + b * fx * (1.0 - fy) + c * (1.0 - fx) * fy + d * fx * fy;
        let dx = (b - a) * (1.0 - fy) + (d - c) * fy;
        let dy = (c - a) * (1.0 - fx) + (d - b) * fx;
        (v, [dx, dy])
    }

    /// Eq. (29)–(30): from `start`, steps of `step_px` along the normalised
    /// gradient of ψ (the steepest descent of Φ = 1 − ψ) until the goal is
    /// within one step. Fails with a [`PlanError`] instead of looping.
    pub fn descend(
        &self,
        start: [f64; 2],
        step_px: f64,
        max_steps: usize,
    ) -> Result<Path, PlanError> {
        let cell = |p: [f64; 2]| (p[0].floor() as usize, p[1].floor() as usize);
        let inside = |p: [f64; 2]| {
            p[0] >= 0.0 && p[1] >= 0.0 && p[0] < self.width as f64 && p[1] < self.height as f64
        };
        if !inside(start) || {
            let (x, y) = cell(start);
            self.is_wall(x, y)
        } {
            return Err(PlanError::StartBlocked {
                x: start[0],
                y: start[1],
            });
        }
        let goal = self.goal_px;
        let mut p = start;
        let mut points = vec![p];
        let mut length = 0.0;
        let mut best = self.sample(p).0;
        let mut since_best = 0;
        for steps in 0..max_steps {
            let dist = ((goal[0] - p[0]).powi(2) + (goal[1] - p[1]).powi(2)).sqrt();
            let (cx, cy) = cell(p);
            if dist <= step_px || self.is_goal(cx, cy) {
                points.push(goal);
                length += dist;
                return Ok(Path {
                    points,
                    length_px: length,
                });
            }
            let (v, g) = self.sample(p);
            let norm = (g[0] * g[0] + g[1] * g[1]).sqrt();
            if !(norm > 1e-300) || !norm.is_finite() {
                return Err(PlanError::Flat { x: p[0], y: p[1] });
            }
            let next = [p[0] + step_px * g[0] / norm, p[1] + step_px * g[1] / norm];
            let (nx, ny) = cell(next);
            if !inside(next) || self.is_wall(nx, ny) {
                return Err(PlanError::HitObstacle {
                    x: next[0],
                    y: next[1],
                });
            }
            p = next;
            points.push(p);
            length += step_px;
            // Progress is measured by ψ, which rises along the descent.
            if v > best * (1.0 + 1e-12) {
                best = v;
                since_best = 0;
            } else {
                since_best += 1;
                if since_best > 50 {
                    return Err(PlanError::Stalled {
                        x: p[0],
                        y: p[1],
                        steps,
                    });
                }
            }
        }
        Err(PlanError::TooLong(max_steps))
    }
}

#[cfg(test)]
mod tests {
    use crate::{solve, Mask, PlanError, Problem, SolveParams, Solver};

    #[test]
    fn path_goes_around_a_wall_without_touching_it() {
        let n = 96;
        let mut m = Mask::new(n, n);
        for y in 0..70 {
            for x in 46..50 {
                m.set(x, y, true);
            }
        }
        let p = Problem::new(m, [80.0, 20.0]).unwrap();
        let (psi, _) = solve(&p, Solver::Multigrid, &SolveParams::default()).unwrap();
        let path = psi.descend([15.0, 20.0], 0.5, 10_000).unwrap();
        assert_eq!(*path.points.last().unwrap(), [80.0, 20.0]);
        assert!(path
            .points
            .iter()
            .all(|q| !p.mask().get(q[0] as usize, q[1] as usize)));
        // It has to go below the wall's end at y = 70.
        assert!(path.points.iter().any(|q| q[1] > 70.0));
    }

    #[test]
    fn long_narrow_corridor_still_reaches_the_goal() {
        // A serpentine corridor 6 px wide and about 700 px long: Φ = 1 − ψ
        // is flat to far below 1e-16 at its far end, ψ is not.
        let (w, h) = (128, 64);
        let mut m = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                m.set(x, y, true);
            }
        }
        let mut carve = |x0: usize, x1: usize, y0: usize, y1: usize| {
            for y in y0..y1 {
                for x in x0..x1 {
                    m.set(x, y, false);
                }
            }
        };
        let rows = [4, 16, 28, 40, 52];
        for (k, &y) in rows.iter().enumerate() {
            carve(4, 124, y, y + 6);
            if k + 1 < rows.len() {
                let x = if k % 2 == 0 { 118 } else { 4 };
                carve(x, x + 6, y, rows[k + 1] + 6);
            }
        }
        let p = Problem::new(m, [120.0, 55.0]).unwrap();
        let (psi, stats) = solve(
            &p,
            Solver::Multigrid,
            &SolveParams {
                max_iterations: 2000,
                ..SolveParams::default()
            },
        )
        .unwrap();
        // The start's potential is far below what Φ could resolve next to 1.
        let start = [6.0, 7.0];
        assert!(
            psi.sample(start).0 < 1e-17,
            "ψ at the start = {:e}",
            psi.sample(start).0
        );
        let path = psi
            .descend(start, 0.5, 100_000)
            .unwrap_or_else(|e| panic!("{e} after {stats:?}"));
        assert!(path.length_px > 550.0, "{}", path.length_px);
    }

    #[test]
    fn a_goal_walled_off_from_the_start_fails_cleanly() {
        let n = 40;
        let mut m = Mask::new(n, n);
        for y in 0..n {
            m.set(20, y, true);
        }
        let p = Problem::new(m, [30.0, 20.0]).unwrap();
        let (psi, _) = solve(&p, Solver::Sor, &SolveParams::default()).unwrap();
        assert!(matches!(
            psi.descend([5.0, 20.0], 0.5, 10_000),
            Err(PlanError::Flat { .. })
        ));
        assert!(matches!(
            psi.descend([20.5, 20.0], 0.5, 10_000),
            Err(PlanError::StartBlocked { .. })
        ));
    }
}
