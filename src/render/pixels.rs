//! Which pixels a span of the image covers: the integer rounding the raster, the outline and its
//! distance band share, written without the library's `floor` and `ceil`: those are libm calls on
//! baseline x86-64, and for the fit's triangles, most under a pixel across, they were a third of
//! the raster's instructions.

/// ⌊x⌋ as an integer, saturating (NaN gives 0).
#[inline]
pub(super) fn floor_i(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t.saturating_sub(1) } else { t }
}

/// ⌈x⌉ as an integer, saturating (NaN gives 0).
#[inline]
pub(super) fn ceil_i(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x { t.saturating_add(1) } else { t }
}

/// The pixels of `0..n` whose centres lie in [lo, hi] (offset by `origin`), as a half-open range.
#[inline]
pub(super) fn centres(lo: f64, hi: f64, origin: usize, n: usize) -> std::ops::Range<usize> {
    let first = ceil_i(lo - 0.5 - origin as f64).max(0);
    let last = floor_i(hi - 0.5 - origin as f64).min(n as i64 - 1);
    if first > last { 0..0 } else { first as usize..last as usize + 1 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_matches_the_library_and_saturates() {
        for x in [-2.5, -2.0, -1e-300, -0.0, 0.0, 0.3, 1.0, 7.999_999, 1e15 + 0.5] {
            assert_eq!(floor_i(x), x.floor() as i64, "floor {x}");
            assert_eq!(ceil_i(x), x.ceil() as i64, "ceil {x}");
        }
        assert_eq!(floor_i(f64::NEG_INFINITY), i64::MIN);
        assert_eq!(ceil_i(f64::INFINITY), i64::MAX);
        assert_eq!((floor_i(f64::NAN), ceil_i(f64::NAN)), (0, 0));
    }

    #[test]
    fn a_span_covers_the_pixels_whose_centres_it_holds() {
        assert_eq!(centres(0.5, 2.5, 0, 10), 0..3);
        assert_eq!(centres(0.6, 2.4, 0, 10), 1..2);
        assert_eq!(centres(0.6, 1.4, 0, 10), 0..0, "between two centres");
        assert_eq!(centres(-5.0, 100.0, 0, 10), 0..10, "clipped to the grid");
        assert_eq!(centres(12.5, 14.5, 10, 10), 2..5, "offset by the origin");
    }
}
