//! Square binary dilation of a mask grid: the people's masks before the rest counts as background
//! (step 1 of [`super`]) and the depth discontinuities before they are removed (step 3).

/// Square binary dilation with a (2r + 1)² window, by running counts along rows then columns.
pub(super) fn dilate(set: &[bool], width: usize, height: usize, radius: usize) -> Vec<bool> {
    if radius == 0 || !set.contains(&true) {
        return set.to_vec();
    }
    // Along rows: the count of set pixels in [u − r, u + r], kept as the window slides.
    let mut rows = vec![false; set.len()];
    for (src, dst) in set.chunks_exact(width).zip(rows.chunks_exact_mut(width)) {
        let mut count: usize = src[..radius.min(width)].iter().map(|&b| usize::from(b)).sum();
        for (u, out) in dst.iter_mut().enumerate() {
            if u + radius < width {
                count += usize::from(src[u + radius]);
            }
            if u > radius {
                count -= usize::from(src[u - radius - 1]);
            }
            *out = count > 0;
        }
    }
    // Along columns: one count per column, updated a whole row at a time (contiguous memory).
    fn add(counts: &mut [u32], row: &[bool], sign: i32) {
        for (c, &b) in counts.iter_mut().zip(row) {
            *c = c.wrapping_add_signed(sign * i32::from(b));
        }
    }
    let row = |v: usize| &rows[v * width..(v + 1) * width];
    let mut counts = vec![0u32; width];
    let mut out = vec![false; set.len()];
    for v in 0..radius.min(height) {
        add(&mut counts, row(v), 1);
    }
    for v in 0..height {
        if v + radius < height {
            add(&mut counts, row(v + radius), 1);
        }
        if v > radius {
            add(&mut counts, row(v - radius - 1), -1);
        }
        for (o, &c) in out[v * width..(v + 1) * width].iter_mut().zip(&counts) {
            *o = c > 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::scene::floor_plane::SplitMix;

    #[test]
    fn dilation_matches_a_window_search() {
        let (w, h) = (13, 7);
        let set: Vec<bool> = (0..w * h).map(|i| SplitMix(i as u64).next().is_multiple_of(11)).collect();
        for r in 0..4 {
            let fast = dilate(&set, w, h, r);
            for (i, &fast) in fast.iter().enumerate() {
                let (u, v) = ((i % w) as isize, (i / w) as isize);
                let r = r as isize;
                let slow = (-r..=r).any(|dv| {
                    (-r..=r).any(|du| {
                        let (x, y) = (u + du, v + dv);
                        x >= 0
                            && y >= 0
                            && x < w as isize
                            && y < h as isize
                            && set[y as usize * w + x as usize]
                    })
                });
                assert_eq!(fast, slow, "r {r} pixel {i}");
            }
        }
    }
}
