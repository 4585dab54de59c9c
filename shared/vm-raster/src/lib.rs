//! [internal] A small RGB canvas for figures: filled convex polygons, thick
//! lines, discs, rings and crosses, with alpha blending, written out as PNG.
//!
//! It knows pixels only: no cameras, no geometry beyond 2-D. Coordinates are
//! pixel units with the origin at the top-left corner of the top-left pixel,
//! the convention of `vm_world::Camera`.
//!
//! ```
//! use vm_raster::{Canvas, Rgb};
//! let mut c = Canvas::new(64, 64, Rgb(0, 0, 0));
//! c.fill_disc([32.0, 32.0], 5.0, Rgb(255, 0, 0), 1.0);
//! assert_eq!(c.pixel(32, 32), Rgb(255, 0, 0));
//! assert_eq!(c.pixel(0, 0), Rgb(0, 0, 0));
//! ```
#![deny(missing_docs)]

/// An 8-bit RGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

/// Why an image could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("cannot encode {path}: {source}")]
    Encode {
        /// The file.
        path: String,
        /// The cause.
        source: png::EncodingError,
    },
}

/// An RGB image in row-major order.
#[derive(Clone, Debug)]
pub struct Canvas {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: Rgb) -> Self {
        let mut data = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            data.extend_from_slice(&[bg.0, bg.1, bg.2]);
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The colour of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = ((y * self.width + x) * 3) as usize;
        Rgb(self.data[i], self.data[i + 1], self.data[i + 2])
    }

    /// Blends `c` over pixel `(x, y)` with opacity `alpha`; ignores pixels
    /// outside the canvas.
    pub fn blend(&mut self, x: i64, y: i64, c: Rgb, alpha: f64) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = ((y as u32 * self.width + x as u32) * 3) as usize;
        let a = alpha.clamp(0.0, 1.0);
        for (k, v) in [c.0, c.1, c.2].into_iter().enumerate() {
            let old = self.data[i + k] as f64;
            self.data[i + k] = (old + (v as f64 - old) * a).round() as u8;
        }
    }

    /// Fills a convex polygon (vertices in either winding), sampling pixel
    /// centres.
    pub fn fill_convex_polygon(&mut self, pts: &[[f64; 2]], c: Rgb, alpha: f64) {
        if pts.len() < 3 {
            return;
        }
        let ymin = pts
            .iter()
            .map(|p| p[1])
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i64;
        let ymax = pts
            .iter()
            .map(|p| p[1])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(self.height as f64) as i64;
        for y in ymin..ymax {
            let yc = y as f64 + 0.5;
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for k in 0..pts.len() {
                let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
                if (a[1] <= yc && b[1] > yc) || (b[1] <= yc && a[1] > yc) {
                    let x = a[0] + (yc - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            if lo <= hi {
                let (x0, x1) = ((lo - 0.5).ceil() as i64, (hi - 0.5).floor() as i64);
                for x in x0..=x1 {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    /// Fills a disc of radius `r` around `center`.
    pub fn fill_disc(&mut self, center: [f64; 2], r: f64, c: Rgb, alpha: f64) {
        self.fill_annulus(center, 0.0, r, c, alpha);
    }

    /// Draws a ring (circle outline) of radius `r` and the given width.
    pub fn ring(&mut self, center: [f64; 2], r: f64, width: f64, c: Rgb, alpha: f64) {
        self.fill_annulus(
            center,
            (r - width / 2.0).max(0.0),
            r + width / 2.0,
            c,
            alpha,
        );
    }

    /// Blends every pixel whose centre lies between radii `ri` and `ro`.
    fn fill_annulus(&mut self, center: [f64; 2], ri: f64, ro: f64, c: Rgb, alpha: f64) {
        let (x0, x1) = (
            (center[0] - ro).floor() as i64,
            (center[0] + ro).ceil() as i64,
        );
        let (y0, y1) = (
            (center[1] - ro).floor() as i64,
            (center[1] + ro).ceil() as i64,
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - center[0], y as f64 + 0.5 - center[1]);
                let d2 = dx * dx + dy * dy;
                if d2 <= ro * ro && d2 >= ri * ri {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    /// Draws a line segment `width` pixels wide (a capsule).
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: Rgb, alpha: f64) {
        let r = width / 2.0;
        let (x0, x1) = (
            (a[0].min(b[0]) - r).floor() as i64,
            (a[0].max(b[0]) + r).ceil() as i64,
        );
        let (y0, y1) = (
            (a[1].min(b[1]) - r).floor() as i64,
            (a[1].max(b[1]) + r).ceil() as i64,
        );
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        // Guard against huge segments from points far outside the image.
        if (x1 - x0) > 4 * self.width as i64 + 64 || (y1 - y0) > 4 * self.height as i64 + 64 {
            return;
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f64 + 0.5 - a[0], y as f64 + 0.5 - a[1]);
                let t = if len2 > 0.0 {
                    ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - t * dx, py - t * dy);
                if ex * ex + ey * ey <= r * r {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    /// Draws an axis-aligned cross of half-size `s`.
    pub fn cross(&mut self, center: [f64; 2], s: f64, width: f64, c: Rgb, alpha: f64) {
        let [x, y] = center;
        self.line([x - s, y], [x + s, y], width, c, alpha);
        self.line([x, y - s], [x, y + s], width, c, alpha);
    }

    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn save_png(&self, path: &std::path::Path) -> Result<(), WriteError> {
        let name = path.display().to_string();
        let file = std::fs::File::create(path).map_err(|source| WriteError::Io {
            path: name.clone(),
            source,
        })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|source| WriteError::Encode {
            path: name.clone(),
            source,
        })?;
        w.write_image_data(&self.data)
            .map_err(|source| WriteError::Encode { path: name, source })
    }
}

/// A heat-map colour for `t` in [0, 1] (dark blue to yellow), as the
/// potential figures use for log10 ψ.
pub fn heat(t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    Rgb(
        (40.0 + 200.0 * t) as u8,
        (40.0 + 120.0 * t * t) as u8,
        (90.0 * (1.0 - t) + 30.0) as u8,
    )
}

/// The convex hull of a point set (Andrew's monotone chain), counter-clockwise.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_fill_covers_pixel_centres_inside() {
        let mut c = Canvas::new(10, 10, Rgb(0, 0, 0));
        c.fill_convex_polygon(
            &[[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]],
            Rgb(9, 9, 9),
            1.0,
        );
        let filled = (0..10)
            .flat_map(|y| (0..10).map(move |x| (x, y)))
            .filter(|&(x, y)| c.pixel(x, y) == Rgb(9, 9, 9))
            .count();
        assert_eq!(filled, 16);
    }

    #[test]
    fn hull_drops_interior_points() {
        let h = convex_hull(&[[0.0, 0.0], [2.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 2.0]]);
        assert_eq!(h.len(), 4);
    }
}
