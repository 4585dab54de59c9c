//! Obstacle masks in pixel space.

/// A binary image: `true` where an obstacle is (or is assumed to be).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    width: usize,
    height: usize,
    data: Vec<bool>,
}

impl Mask {
    /// An empty (all free) mask.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![false; width * height],
        }
    }

    /// A mask from a grey image: a pixel is an obstacle where `is_obstacle`
    /// says so (e.g. the obstacle's grey level in a rendered frame).
    pub fn from_image(
        pixels: &[u8],
        width: usize,
        height: usize,
        is_obstacle: impl Fn(u8) -> bool,
    ) -> Self {
        assert_eq!(pixels.len(), width * height, "image size");
        Self {
            width,
            height,
            data: pixels.iter().map(|&p| is_obstacle(p)).collect(),
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row by row.
    pub(crate) fn cells(&self) -> &[bool] {
        &self.data
    }

    /// Whether pixel `(x, y)` is an obstacle; outside the image counts as one.
    pub fn get(&self, x: usize, y: usize) -> bool {
        x >= self.width || y >= self.height || self.data[y * self.width + x]
    }

    /// Marks pixel `(x, y)`.
    pub fn set(&mut self, x: usize, y: usize, v: bool) {
        if x < self.width && y < self.height {
            self.data[y * self.width + x] = v;
        }
    }

    /// Number of obstacle pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// The mask grown by `margin_px`: every pixel within that Euclidean
    /// distance of an obstacle pixel becomes one. Exact (a two-pass
    /// distance transform per row, then per column), O(pixels · margin).
    pub fn inflate(&self, margin_px: f64) -> Self {
        if !(margin_px > 0.0) {
            return self.clone();
        }
        let r = margin_px.floor() as isize;
        let r2 = margin_px * margin_px;
        // Horizontal distance to the nearest obstacle pixel in each row.
        let (w, h) = (self.width as isize, self.height as isize);
        let mut dx = vec![isize::MAX; self.data.len()];
        for y in 0..h {
            let mut last = isize::MIN / 2;
            for x in 0..w {
                if self.data[(y * w + x) as usize] {
                    last = x;
                }
                dx[(y * w + x) as usize] = x - last;
            }
            let mut next = isize::MAX / 2;
            for x in (0..w).rev() {
                if self.data[(y * w + x) as usize] {
                    next = x;
                }
                let d = &mut dx[(y * w + x) as usize];
                *d = (*d).min(next - x);
            }
        }
        let mut out = Self::new(self.width, self.height);
        for y in 0..h {
            for x in 0..w {
                let mut hit = false;
                for oy in -r..=r {
                    let yy = y + oy;
                    if yy < 0 || yy >= h {
                        continue;
                    }
                    let d = dx[(yy * w + x) as usize];
                    if d <= r && ((d * d + oy * oy) as f64) <= r2 {
                        hit = true;
                        break;
                    }
                }
                out.data[(y * w + x) as usize] = hit;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inflation_is_a_euclidean_disc() {
        let mut m = Mask::new(21, 21);
        m.set(10, 10, true);
        let g = m.inflate(3.0);
        assert!(g.get(13, 10) && g.get(10, 7) && g.get(12, 12));
        assert!(!g.get(14, 10) && !g.get(13, 13));
        // A disc of radius 3 on the integer grid has 29 pixels.
        assert_eq!(g.count(), 29);
    }

    #[test]
    fn outside_the_image_is_an_obstacle() {
        let m = Mask::new(4, 4);
        assert!(m.get(4, 0) && m.get(0, 9));
        assert!(!m.get(3, 3));
    }
}
