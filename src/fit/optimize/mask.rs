//! Person masks as the fit keeps them: one bit per pixel of the box around the set pixels.

/// A row-major mask on the working grid, one bit per pixel of the box around its set pixels:
/// every person-frame keeps two for the whole fit, and a person covers a small part of the
/// picture (about 200 bytes each for a child on 160 × 90, instead of 14 400 as `Vec<bool>`).
#[derive(Debug, Clone)]
pub struct BitMask {
    /// The grid's width and pixel count.
    width: usize,
    len: usize,
    /// The box: first column and row, columns and rows (0 × 0 when nothing is set).
    x0: usize,
    y0: usize,
    columns: usize,
    rows: usize,
    /// Row-major bits of the box.
    words: Vec<u64>,
}

impl BitMask {
    /// `pixels`: row-major, `width` columns.
    pub fn from_bools(pixels: &[bool], width: usize) -> Self {
        let set = || pixels.iter().enumerate().filter(|(_, p)| **p).map(|(i, _)| (i % width, i / width));
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (x, y) in set() {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
        if x1 == 0 {
            (x0, y0) = (0, 0); // nothing set: an empty box
        }
        let (columns, rows) = (x1 - x0, y1 - y0);
        let mut words = vec![0u64; (columns * rows).div_ceil(64)];
        for (x, y) in set() {
            let i = (y - y0) * columns + (x - x0);
            words[i / 64] |= 1 << (i % 64);
        }
        Self { width, len: pixels.len(), x0, y0, columns, rows, words }
    }

    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Sets every pixel of this mask in `out` (row-major, the grid's size).
    pub fn paint_into(&self, out: &mut [bool]) {
        for r in 0..self.rows {
            for c in 0..self.columns {
                let i = r * self.columns + c;
                if self.words[i / 64] >> (i % 64) & 1 == 1 {
                    out[(self.y0 + r) * self.width + self.x0 + c] = true;
                }
            }
        }
    }

    pub fn to_bools(&self) -> Vec<bool> {
        let mut out = vec![false; self.len];
        self.paint_into(&mut out);
        out
    }
}

/// Nearest-neighbour resampling of a mask onto the working grid (pixel centres).
pub fn resample(mask: &image::GrayImage, (w, h): (usize, usize)) -> Vec<bool> {
    let (mw, mh) = mask.dimensions();
    (0..w * h)
        .map(|i| {
            let (c, r) = (i % w, i / w);
            let mc = (((c as f64 + 0.5) * f64::from(mw) / w as f64) as u32).min(mw - 1);
            let mr = (((r as f64 + 0.5) * f64::from(mh) / h as f64) as u32).min(mh - 1);
            mask.get_pixel(mc, mr).0[0] > 0
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bit_masks_keep_every_pixel() {
        // 13 × 10 grids: a scattered mask, a small blob (its box only is stored), nothing.
        let a: Vec<bool> = (0..130).map(|i| i % 3 == 0 || i == 129).collect();
        let b: Vec<bool> =
            (0..130).map(|i| (3..6).contains(&(i % 13)) && (4..9).contains(&(i / 13))).collect();
        for mask in [&a, &b, &vec![false; 130]] {
            let m = BitMask::from_bools(mask, 13);
            assert_eq!(&m.to_bools(), mask);
            assert_eq!(m.count(), mask.iter().filter(|&&p| p).count());
        }
        assert_eq!(BitMask::from_bools(&b, 13).words.len(), 1, "3 × 5 box: one word");
        let mut union = BitMask::from_bools(&a, 13).to_bools();
        BitMask::from_bools(&b, 13).paint_into(&mut union);
        let expected: Vec<bool> = a.iter().zip(&b).map(|(x, y)| *x || *y).collect();
        assert_eq!(union, expected);
    }
}
