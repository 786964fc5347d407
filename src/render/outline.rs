//! The outline of a projected triangle mesh: the boundary, in the image, of the union of its
//! triangles, as pieces of edges. A rendering primitive with no loss in it: the soft silhouette
//! ([`super::soft_silhouette`]) and the silhouette term read it through its distance band
//! ([`super::distance`]).
//!
//! Its points lie on triangle edges, but not on an edge whose two triangles lie on opposite sides
//! of it in the image (the surface goes on across it); the remaining "rim" and open edges are
//! clipped against every other triangle, and what no triangle's interior covers is the outline,
//! as pieces of edges ending at a mesh vertex or where another triangle's edge crosses. Which side
//! of it a pixel is comes from a hard coverage pass over the pixel centres (closed triangles, as
//! [`super::raster`]). Triangles with a vertex closer than [`NEAR_M`] are left out, as in the hard
//! raster.
//!
//! **Cost.** Per call: one pass over the triangles (projected area, coverage of the pixel centres
//! in their boxes), one over the edges (rims), the (rim edge, triangle) pairs whose boxes overlap
//! (a grid of the triangles on the window's pixels; nearest triangle first, and a rim edge stops
//! at the first triangle that leaves nothing of it, which covers about half the tests on a body;
//! with a body's [`RimHints`] the faces that covered an edge last time are tried first, and the
//! grid is built only on the cells of the edges they leave), and the pixels within 3√σ of the
//! outline; pixels outside the body's box cost one count. It
//! grows with the triangles (see the ignored `timing` tests here and in
//! `crate::fit::energy::silhouette`), so the fit draws a decimated render mesh, not the full body.

use std::sync::Mutex;

use glam::{DVec2, DVec3};

use super::edges::MeshEdges;
use super::pixels::{centres, floor_i};
use super::raster::NEAR_M;
use super::soft_silhouette::CUTOFF;
use crate::video::Intrinsics;

/// Outline pieces shorter than this fraction of their edge are dropped: they are the points where
/// two triangles that share an edge meet across a rim, covered on both sides.
const MIN_PIECE: f64 = 1e-12;

/// Where an outline piece ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum End {
    /// At a mesh vertex.
    Vertex(u32),
    /// Where the line through these two vertices (an edge of another triangle) crosses.
    Crossing(u32, u32),
}

/// A piece of the outline: the part t ∈ [t0, t1] of the edge from vertex `a` to vertex `b`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Piece {
    pub(crate) a: u32,
    pub(crate) b: u32,
    pub(crate) t0: f64,
    pub(crate) t1: f64,
    pub(crate) end0: End,
    pub(crate) end1: End,
}

/// The outline on a window of the grid (the body's bounding box grown by the soft silhouette's
/// reach, clipped to the grid): its pieces, the hard coverage and the distance band
/// ([`super::distance`] fills `nearest_d2` and `nearest`).
pub(crate) struct Outline {
    /// [V] projected vertices, px (NaN closer than `NEAR_M`).
    pub(crate) projected: Vec<DVec2>,
    pub(crate) pieces: Vec<Piece>,
    pub(crate) x0: usize,
    pub(crate) y0: usize,
    pub(crate) w: usize,
    pub(crate) h: usize,
    /// [h, w] hard coverage of the pixel centres.
    pub(crate) covered: Vec<bool>,
    /// [h, w] squared distance to the nearest piece, px² (∞ beyond the reach).
    pub(crate) nearest_d2: Vec<f64>,
    /// [h, w] index of that piece.
    pub(crate) nearest: Vec<u32>,
}

/// What an earlier outline of the same body found covering its rim edges: per rim edge it found
/// wholly covered (by mesh edge, ascending), the face that covered the last of it. From one
/// iteration of a fit to the next the body hardly moves, and one face mostly covers such an edge
/// alone again: testing it first spares the edge the grid search. The outline does not depend
/// on the hints — whether an edge is covered does not depend on the order its faces are tested
/// in — so a stale one costs only its test.
#[derive(Debug, Default)]
pub struct RimHints(Mutex<Vec<(u32, u32)>>);

/// A search for the (rim edge, face) overlaps.
type Search = fn(&Outline, &MeshEdges, &[Face], &[Rim], Option<&RimHints>) -> (Vec<Cut>, Vec<bool>);

/// A face that takes part (all three vertices in front, non-zero projected area, near the grid):
/// the sign of its projected area and the window pixels its bounding box touches (inclusive).
#[derive(Debug, Clone, Copy)]
struct Face {
    orientation: i8,
    cells: [u32; 4],
    /// Its projected box.
    lo: DVec2,
    hi: DVec2,
}

/// A rim or open edge: its vertices, bounding box and the window pixels that box touches.
#[derive(Debug, Clone, Copy)]
struct Rim {
    /// The mesh edge.
    edge: u32,
    i: u32,
    j: u32,
    lo: DVec2,
    hi: DVec2,
    cells: [u32; 4],
}

/// A rim edge in a cell of the reference search's grid, with its box.
#[cfg(test)]
#[derive(Debug, Clone, Copy)]
struct Slot {
    lo: DVec2,
    hi: DVec2,
    rim: u32,
}

/// A face that may cut rim edges: its box, centroid, vertices, window cells and its canonical
/// edge lines (see [`Outline::cuts`]).
struct Lines {
    lo: DVec2,
    hi: DVec2,
    centre: DVec2,
    face: u32,
    cells: [u32; 4],
    edges: [(DVec2, DVec2, f64, End); 3],
}

/// The part of a rim edge inside one face: the open interval (lo, hi) of its parameter and what
/// bounds it at each end.
#[derive(Debug, Clone, Copy)]
struct Cut {
    rim: u32,
    lo: f64,
    hi: f64,
    end_lo: End,
    end_hi: End,
}

pub(super) fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Outline {
    /// The outline of the projected mesh. `hints`, for a body drawn again and again (a fit's
    /// iterations), carry what covered its rim edges from one call to the next ([`RimHints`]):
    /// they make it faster, not different.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        vertices: &[DVec3],
        mesh: &MeshEdges,
        k: &Intrinsics,
        width: usize,
        height: usize,
        sigma: f64,
        hints: Option<&RimHints>,
    ) -> Self {
        Self::with_search(vertices, mesh, k, width, height, sigma, hints, Self::cuts)
    }

    /// [`Outline::new`] with the (rim edge, face) pair search given (tests compare searches).
    #[allow(clippy::too_many_arguments)]
    fn with_search(
        vertices: &[DVec3],
        mesh: &MeshEdges,
        k: &Intrinsics,
        width: usize,
        height: usize,
        sigma: f64,
        hints: Option<&RimHints>,
        search: Search,
    ) -> Self {
        let reach = (CUTOFF * sigma).sqrt();
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        let projected: Vec<DVec2> = vertices
            .iter()
            .map(|p| {
                if p.z > NEAR_M {
                    let q = DVec2::new(k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
                    lo = lo.min(q);
                    hi = hi.max(q);
                    q
                } else {
                    DVec2::NAN
                }
            })
            .collect();
        let x = centres(lo.x - reach, hi.x + reach, 0, width);
        let y = centres(lo.y - reach, hi.y + reach, 0, height);
        let (w, h) = (x.len(), y.len());
        let mut outline = Self {
            projected,
            pieces: Vec::new(),
            x0: x.start,
            y0: y.start,
            w,
            h,
            covered: vec![false; w * h],
            nearest_d2: vec![f64::INFINITY; w * h],
            nearest: vec![u32::MAX; w * h],
        };
        if w == 0 || h == 0 {
            return outline;
        }
        let faces = outline.cover(mesh, reach);
        let rims = outline.rims(mesh, &faces);
        if !rims.is_empty() {
            let (cuts, covered) = search(&outline, mesh, &faces, &rims, hints);
            outline.clip(&rims, &cuts, &covered);
            outline.stamp(reach);
        }
        outline
    }

    pub(crate) fn vertex(&self, i: u32) -> DVec2 {
        self.projected[i as usize]
    }

    /// The window pixels touched by the box [lo, hi] (clamped to the window), inclusive.
    #[inline(always)]
    fn cells(&self, lo: DVec2, hi: DVec2) -> [u32; 4] {
        let clamp =
            |v: f64, origin: usize, n: usize| floor_i(v - origin as f64).clamp(0, n as i64 - 1) as u32;
        [
            clamp(lo.x, self.x0, self.w),
            clamp(lo.y, self.y0, self.h),
            clamp(hi.x, self.x0, self.w),
            clamp(hi.y, self.y0, self.h),
        ]
    }

    /// The faces that take part, and the hard coverage of the window's pixel centres by them.
    fn cover(&mut self, mesh: &MeshEdges, reach: f64) -> Vec<Face> {
        // Nothing beyond the reach of the grid's pixel centres matters.
        let (rx0, ry0) = (self.x0 as f64 - reach, self.y0 as f64 - reach);
        let (rx1, ry1) = ((self.x0 + self.w) as f64 + reach, (self.y0 + self.h) as f64 + reach);
        let (x0, y0) = (self.x0 as f64 + 0.5, self.y0 as f64 + 0.5);
        let blank = Face { orientation: 0, cells: [0; 4], lo: DVec2::ZERO, hi: DVec2::ZERO };
        let mut faces = vec![blank; mesh.faces.len()];
        for (face, out) in mesh.faces.iter().zip(&mut faces) {
            let [a, b, c] = face.map(|i| self.vertex(i));
            let area = cross(b - a, c - a);
            // NaN: a vertex behind the near plane.
            if area == 0.0 || !area.is_finite() {
                continue;
            }
            let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
            if hi.x < rx0 || hi.y < ry0 || lo.x > rx1 || lo.y > ry1 {
                continue;
            }
            *out = Face { orientation: if area > 0.0 { 1 } else { -1 }, cells: self.cells(lo, hi), lo, hi };
            let xs = centres(lo.x, hi.x, self.x0, self.w);
            if xs.is_empty() {
                continue;
            }
            let s = area.signum();
            for py in centres(lo.y, hi.y, self.y0, self.h) {
                let row = &mut self.covered[py * self.w..(py + 1) * self.w];
                for px in xs.clone() {
                    let p = DVec2::new(x0 + px as f64, y0 + py as f64);
                    if s * cross(b - a, p - a) >= 0.0
                        && s * cross(c - b, p - b) >= 0.0
                        && s * cross(a - c, p - c) >= 0.0
                    {
                        row[px] = true;
                    }
                }
            }
        }
        faces
    }

    /// The rim and open edges near the grid: some face on them, and not faces on both sides.
    fn rims(&self, mesh: &MeshEdges, faces: &[Face]) -> Vec<Rim> {
        let mut rims = Vec::new();
        for (e, &[i, j]) in mesh.edges.iter().enumerate() {
            let incident = &mesh.incidences[mesh.start[e] as usize..mesh.start[e + 1] as usize];
            let (mut left, mut right) = (false, false);
            for &(f, forward) in incident {
                let side = faces[f as usize].orientation * if forward { 1 } else { -1 };
                left |= side > 0;
                right |= side < 0;
            }
            if left != right {
                let (a, b) = (self.vertex(i), self.vertex(j));
                let (lo, hi) = (a.min(b), a.max(b));
                rims.push(Rim { edge: e as u32, i, j, lo, hi, cells: self.cells(lo, hi) });
            }
        }
        rims
    }

    /// Every (rim edge, face) overlap that matters, rim edge by rim edge through a grid of the
    /// faces on the window's pixels: the cuts of each rim edge in face order, and which rim
    /// edges are wholly covered (they have no cuts listed and leave no piece).
    ///
    /// Most rim edges lie behind the body and are covered; testing the faces nearest to an edge
    /// first and stopping once its cuts leave nothing of it halves the tests. That is exact: what
    /// [`Outline::clip`] leaves of an edge is the parts of it no cut covers that are longer than
    /// `MIN_PIECE`, whatever the order of the cuts (only which of two cuts ending at the very
    /// same point names a piece's end depends on it, and surviving edges are clipped in face
    /// order).
    ///
    /// With `hints`, a rim edge the last call found covered is first tested against the faces
    /// that covered it then, and is done if they cover it again; the grid is then built only on
    /// the cells of the edges left, and holds only the faces that reach them. The hints are then
    /// replaced by this call's.
    fn cuts(
        &self,
        mesh: &MeshEdges,
        faces: &[Face],
        rims: &[Rim],
        hints: Option<&RimHints>,
    ) -> (Vec<Cut>, Vec<bool>) {
        let mut dead = vec![false; rims.len()];
        // This call's hints, (edge, face) by edge, each edge's faces in the order they cut it.
        let mut covering: Vec<(u32, u32)> = Vec::new();
        let mut guard = hints.map(|h| h.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner));
        let last = guard.as_deref_mut().map(std::mem::take).unwrap_or_default();
        // Every face that takes part and whose box meets the rim edges' box, with its lines.
        let (mut rlo, mut rhi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for rim in rims {
            rlo = rlo.min(rim.lo);
            rhi = rhi.max(rim.hi);
        }
        let mut active: Vec<Lines> = Vec::with_capacity(faces.len());
        let mut active_of = vec![u32::MAX; faces.len()];
        for (f, face) in faces.iter().enumerate() {
            let (lo, hi) = (face.lo, face.hi);
            if face.orientation == 0 || hi.x < rlo.x || hi.y < rlo.y || lo.x > rhi.x || lo.y > rhi.y {
                continue;
            }
            active_of[f] = active.len() as u32;
            active.push(self.lines(mesh, f as u32, face));
        }
        let mut pending: Vec<u32> = Vec::with_capacity(rims.len());
        {
            // Rims come in mesh-edge order, as the hints.
            let mut hint = 0;
            let mut open = Open::default();
            for (r, rim) in rims.iter().enumerate() {
                while hint < last.len() && last[hint].0 < rim.edge {
                    hint += 1;
                }
                let first = hint;
                while hint < last.len() && last[hint].0 == rim.edge {
                    hint += 1;
                }
                let (a, b) = (self.vertex(rim.i), self.vertex(rim.j));
                open.reset();
                let before = covering.len();
                for &(_, f) in &last[first..hint] {
                    let Some(lines) = active_of.get(f as usize).and_then(|&n| active.get(n as usize)) else {
                        continue;
                    };
                    if let Some(cut) = cut_by(lines, rim, a, b, r as u32) {
                        covering.push((rim.edge, f));
                        if open.remove(&cut) {
                            break;
                        }
                    }
                }
                if first < hint && open.is_empty() {
                    dead[r] = true;
                } else {
                    covering.truncate(before);
                    pending.push(r as u32);
                }
            }
        }
        let mut cuts = Vec::with_capacity(4 * pending.len());
        if !pending.is_empty() {
            self.search(&active, rims, &pending, &mut cuts, &mut dead, &mut covering);
        }
        if let Some(guard) = guard.as_deref_mut() {
            // Stable: each edge's faces keep their order.
            covering.sort_by_key(|&(edge, _)| edge);
            *guard = covering;
        }
        (cuts, dead)
    }

    /// A face's box, centroid and canonical edge lines (see [`Outline::search`]).
    fn lines(&self, mesh: &MeshEdges, f: u32, face: &Face) -> Lines {
        let corners = mesh.faces[f as usize];
        let v = corners.map(|i| self.vertex(i));
        // The canonical edge lines g(p) = cross(V_j − V_i, p − V_i), i < j: every face on an
        // edge evaluates them identically, so two meeting across it agree to the last bit;
        // `sign` makes them positive inside this face.
        let mut edges = [(DVec2::ZERO, DVec2::ZERO, 0.0, End::Vertex(0)); 3];
        for c in 0..3 {
            let (p, q) = (corners[c], corners[(c + 1) % 3]);
            let (i, j) = (p.min(q), p.max(q));
            let (vi, vj) = (self.vertex(i), self.vertex(j));
            let sign = if (face.orientation > 0) == (p < q) { 1.0 } else { -1.0 };
            edges[c] = (vi, vj - vi, sign, End::Crossing(i, j));
        }
        let centre = (v[0] + v[1] + v[2]) / 3.0;
        Lines { lo: face.lo, hi: face.hi, centre, face: f, cells: face.cells, edges }
    }

    /// The grid search of [`Outline::cuts`] over the faces `active` (in face order) for the rim
    /// edges `pending`: their cuts go to `cuts` (in face order per edge), the wholly covered ones
    /// are marked `dead` and the faces that covered them go to `covering`.
    #[allow(clippy::too_many_arguments)]
    fn search(
        &self,
        active: &[Lines],
        rims: &[Rim],
        pending: &[u32],
        cuts: &mut Vec<Cut>,
        dead: &mut [bool],
        covering: &mut Vec<(u32, u32)>,
    ) {
        // A rim edge and a face whose boxes overlap share a block of cells; the pair is taken in
        // the first of them, (max of the first columns, max of the first rows). So each cell
        // lists its faces in four groups, by whether the face's box starts in the cell's column
        // and row: [row only, both, column only, neither]. A rim edge reads them all in its own
        // first cell, the first two along its first column, the middle two along its first row,
        // and only "both" elsewhere: it meets each face once. Only the cells the pending edges
        // cover are read, so only those are filled.
        let group = |cells: &[u32; 4], x: usize, y: usize| {
            let (column, row) = (x == cells[0] as usize, y == cells[1] as usize);
            match (column, row) {
                (false, true) => 0,
                (true, true) => 1,
                (true, false) => 2,
                (false, false) => 3,
            }
        };
        let mut read = vec![false; self.w * self.h];
        // Only faces whose boxes meet the rim edges' can cut them.
        let (mut rlo, mut rhi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for &r in pending {
            let rim = &rims[r as usize];
            rlo = rlo.min(rim.lo);
            rhi = rhi.max(rim.hi);
            let [x0, y0, x1, y1] = rim.cells.map(|c| c as usize);
            for y in y0..=y1 {
                read[y * self.w + x0..=y * self.w + x1].fill(true);
            }
        }
        let cells = self.w * self.h;
        let mut start = vec![0u32; 4 * cells + 1];
        // Per active face, whether it reaches a cell that is read.
        let mut reaches = vec![false; active.len()];
        for (lines, reaches) in active.iter().zip(&mut reaches) {
            let (lo, hi) = (lines.lo, lines.hi);
            if hi.x < rlo.x || hi.y < rlo.y || lo.x > rhi.x || lo.y > rhi.y {
                continue;
            }
            let [x0, y0, x1, y1] = lines.cells.map(|c| c as usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let slot = y * self.w + x;
                    *reaches |= read[slot];
                    start[4 * slot + group(&lines.cells, x, y) + 1] += u32::from(read[slot]);
                }
            }
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut fill = start.clone();
        // The boxes go in the cells themselves: the faces' lines are read only for the few that
        // overlap.
        let mut in_cell = vec![(DVec2::ZERO, DVec2::ZERO, 0u32); start[4 * cells] as usize];
        for (n, lines) in active.iter().enumerate() {
            if !reaches[n] {
                continue;
            }
            let [x0, y0, x1, y1] = lines.cells.map(|c| c as usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if !read[y * self.w + x] {
                        continue;
                    }
                    let at = &mut fill[4 * (y * self.w + x) + group(&lines.cells, x, y)];
                    in_cell[*at as usize] = (lines.lo, lines.hi, n as u32);
                    *at += 1;
                }
            }
        }

        let mut hits = vec![0u32; active.len()];
        let mut found: Vec<(u32, Cut)> = Vec::new();
        let mut open = Open::default();
        for &r in pending {
            let rim = &rims[r as usize];
            let (a, b) = (self.vertex(rim.i), self.vertex(rim.j));
            let [x0, y0, x1, y1] = rim.cells.map(|c| c as usize);
            // The faces whose boxes overlap the edge's, gathered without a branch each (whether
            // a box overlaps is a coin toss the branch predictor loses).
            let mut n = 0;
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let base = 4 * (y * self.w + x);
                    let (first, last) = match (x == x0, y == y0) {
                        (true, true) => (0, 4),
                        (true, false) => (0, 2),
                        (false, true) => (1, 3),
                        (false, false) => (1, 2),
                    };
                    for &(lo, hi, m) in &in_cell[start[base + first] as usize..start[base + last] as usize] {
                        let miss =
                            (hi.x < rim.lo.x) | (hi.y < rim.lo.y) | (lo.x > rim.hi.x) | (lo.y > rim.hi.y);
                        hits[n] = m;
                        n += usize::from(!miss);
                    }
                }
            }
            // The face nearest the edge's middle first: it is the likeliest to cover it all.
            let middle = 0.5 * (a + b);
            let (mut nearest, mut best) = (f64::INFINITY, 0);
            for (h, &m) in hits[..n].iter().enumerate() {
                let d2 = (active[m as usize].centre - middle).length_squared();
                let closer = d2 < nearest;
                nearest = if closer { d2 } else { nearest };
                best = if closer { h } else { best };
            }
            if n > 0 {
                hits.swap(0, best);
            }
            found.clear();
            open.reset();
            for &m in &hits[..n] {
                let face = &active[m as usize];
                let Some(cut) = cut_by(face, rim, a, b, r) else {
                    continue;
                };
                found.push((face.face, cut));
                if open.remove(&cut) {
                    break;
                }
            }
            if open.is_empty() {
                dead[r as usize] = true;
                covering.extend(found.iter().map(|&(face, _)| (rim.edge, face)));
                continue;
            }
            // Few cuts per edge: an insertion sort (stable) into face order.
            for i in 1..found.len() {
                let mut j = i;
                while j > 0 && found[j - 1].0 > found[j].0 {
                    found.swap(j - 1, j);
                    j -= 1;
                }
            }
            cuts.extend(found.iter().map(|&(_, cut)| cut));
        }
    }

    /// The previous pair search, kept as the reference that `cuts` must reproduce exactly.
    #[cfg(test)]
    fn cuts_reference(
        &self,
        mesh: &MeshEdges,
        faces: &[Face],
        rims: &[Rim],
        _: Option<&RimHints>,
    ) -> (Vec<Cut>, Vec<bool>) {
        // A face and a rim edge whose boxes overlap share a block of cells; the pair is taken in
        // the first of them, (max of the first columns, max of the first rows). So each cell
        // lists its rim edges in four groups, by whether the edge's box starts in the cell's
        // column and row: [row only, both, column only, neither]. A face reads them all in its
        // own first cell, the first two along its first column, the middle two along its first
        // row, and only "both" elsewhere: it meets each rim edge once.
        let group = |rim: &Rim, x: usize, y: usize| {
            let (column, row) = (x == rim.cells[0] as usize, y == rim.cells[1] as usize);
            match (column, row) {
                (false, true) => 0,
                (true, true) => 1,
                (true, false) => 2,
                (false, false) => 3,
            }
        };
        let cells = self.w * self.h;
        let mut start = vec![0u32; 4 * cells + 1];
        for rim in rims {
            let [x0, y0, x1, y1] = rim.cells.map(|c| c as usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    start[4 * (y * self.w + x) + group(rim, x, y) + 1] += 1;
                }
            }
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut fill = start.clone();
        let blank = Slot { lo: DVec2::ZERO, hi: DVec2::ZERO, rim: 0 };
        let mut in_cell = vec![blank; start[4 * cells] as usize];
        for (r, rim) in rims.iter().enumerate() {
            let [x0, y0, x1, y1] = rim.cells.map(|c| c as usize);
            let slot = Slot { lo: rim.lo, hi: rim.hi, rim: r as u32 };
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let at = &mut fill[4 * (y * self.w + x) + group(rim, x, y)];
                    in_cell[*at as usize] = slot;
                    *at += 1;
                }
            }
        }

        let mut cuts = Vec::new();
        for (f, face) in faces.iter().enumerate() {
            if face.orientation == 0 {
                continue;
            }
            let [x0, y0, x1, y1] = face.cells.map(|c| c as usize);
            let near = (y0..=y1).any(|y| start[4 * (y * self.w + x0)] != start[4 * (y * self.w + x1 + 1)]);
            if !near {
                continue;
            }
            let corners = mesh.faces[f];
            let v = corners.map(|i| self.vertex(i));
            let (lo, hi) = (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]));
            // The canonical edge lines g(p) = cross(V_j − V_i, p − V_i), i < j: every face on an
            // edge evaluates them identically, so two meeting across it agree to the last bit;
            // `sign` makes them positive inside this face.
            let mut edges = [(DVec2::ZERO, DVec2::ZERO, 0.0, End::Vertex(0)); 3];
            for c in 0..3 {
                let (p, q) = (corners[c], corners[(c + 1) % 3]);
                let (i, j) = (p.min(q), p.max(q));
                let (vi, vj) = (self.vertex(i), self.vertex(j));
                let sign = if (face.orientation > 0) == (p < q) { 1.0 } else { -1.0 };
                edges[c] = (vi, vj - vi, sign, End::Crossing(i, j));
            }
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let base = 4 * (y * self.w + x);
                    let (first, last) = match (x == x0, y == y0) {
                        (true, true) => (0, 4),
                        (true, false) => (0, 2),
                        (false, true) => (1, 3),
                        (false, false) => (1, 2),
                    };
                    for slot in &in_cell[start[base + first] as usize..start[base + last] as usize] {
                        if hi.x < slot.lo.x || hi.y < slot.lo.y || lo.x > slot.hi.x || lo.y > slot.hi.y {
                            continue;
                        }
                        let rim = &rims[slot.rim as usize];
                        if corners.contains(&rim.i) && corners.contains(&rim.j) {
                            continue;
                        }
                        if let Some(cut) = inside(&edges, slot.rim, self.vertex(rim.i), self.vertex(rim.j)) {
                            cuts.push(cut);
                        }
                    }
                }
            }
        }
        (cuts, vec![false; rims.len()])
    }

    /// The outline pieces: each rim edge minus its cuts (none of the edges marked `covered`).
    fn clip(&mut self, rims: &[Rim], cuts: &[Cut], covered: &[bool]) {
        let mut first = vec![0u32; rims.len() + 1];
        for cut in cuts {
            first[cut.rim as usize + 1] += 1;
        }
        for i in 1..first.len() {
            first[i] += first[i - 1];
        }
        let mut at = first.clone();
        let mut order = vec![0u32; cuts.len()];
        for (n, cut) in cuts.iter().enumerate() {
            order[at[cut.rim as usize] as usize] = n as u32;
            at[cut.rim as usize] += 1;
        }
        let mut open: Vec<Piece> = Vec::new();
        let mut next: Vec<Piece> = Vec::new();
        for (r, rim) in rims.iter().enumerate() {
            if covered[r] {
                continue;
            }
            open.clear();
            open.push(Piece {
                a: rim.i,
                b: rim.j,
                t0: 0.0,
                t1: 1.0,
                end0: End::Vertex(rim.i),
                end1: End::Vertex(rim.j),
            });
            for &n in &order[first[r] as usize..first[r + 1] as usize] {
                let cut = cuts[n as usize];
                next.clear();
                for piece in &open {
                    if cut.hi <= piece.t0 || cut.lo >= piece.t1 {
                        next.push(*piece);
                        continue;
                    }
                    if cut.lo - piece.t0 > MIN_PIECE {
                        next.push(Piece { t1: cut.lo, end1: cut.end_lo, ..*piece });
                    }
                    if piece.t1 - cut.hi > MIN_PIECE {
                        next.push(Piece { t0: cut.hi, end0: cut.end_hi, ..*piece });
                    }
                }
                std::mem::swap(&mut open, &mut next);
                if open.is_empty() {
                    break;
                }
            }
            self.pieces.extend_from_slice(&open);
        }
    }
}

/// The part of the rim edge a → b strictly inside a face given by its three edges (a point on
/// the canonical line, its direction, the sign that makes it positive inside, the edge), or
/// `None` if there is none.
#[cfg(test)]
fn inside(edges: &[(DVec2, DVec2, f64, End); 3], rim: u32, a: DVec2, b: DVec2) -> Option<Cut> {
    let mut g = [(0.0, 0.0); 3];
    let mut outside = false;
    for (c, &(vi, d, sign, _)) in edges.iter().enumerate() {
        let (g0, g1) = (cross(d, a - vi), cross(d, b - vi));
        g[c] = (g0, g1);
        // Most candidates miss: decide that without a branch per edge.
        outside |= (sign * g0 <= 0.0) & (sign * g1 <= 0.0);
    }
    if outside {
        return None;
    }
    let mut cut = Cut { rim, lo: 0.0, hi: 1.0, end_lo: End::Vertex(u32::MAX), end_hi: End::Vertex(u32::MAX) };
    for (&(g0, g1), &(_, _, sign, end)) in g.iter().zip(edges) {
        let (f0, f1) = (sign * g0, sign * g1);
        if f0 > 0.0 && f1 > 0.0 {
            continue;
        }
        let t = g0 / (g0 - g1);
        if f0 > 0.0 {
            if t < cut.hi {
                cut.hi = t;
                cut.end_hi = end;
            }
        } else if t > cut.lo {
            cut.lo = t;
            cut.end_lo = end;
        }
    }
    (cut.lo < cut.hi).then_some(cut)
}

/// The cut of the rim edge a → b (rim number `r`) by the face of `lines`, if there is one: the
/// search's own test of that face (its box against the edge's, its edge lines, its cut). A face
/// the rim edge is an edge of gives none: its canonical line through the rim edge is exactly 0
/// at both ends (a − vᵢ is 0 or the line's own direction), so the edge lies "outside" it.
#[inline]
fn cut_by(lines: &Lines, rim: &Rim, a: DVec2, b: DVec2, r: u32) -> Option<Cut> {
    let (lo, hi) = (lines.lo, lines.hi);
    if (hi.x < rim.lo.x) | (hi.y < rim.lo.y) | (lo.x > rim.hi.x) | (lo.y > rim.hi.y) {
        return None;
    }
    let (g, outside) = edge_values(&lines.edges, a, b);
    if outside {
        return None;
    }
    let (cut, true) = cut_of(&g, &lines.edges, r) else {
        return None;
    };
    Some(cut)
}

/// What is left of a rim edge as its cuts are taken away: (t0, t1) pieces, as
/// [`Outline::clip`] computes them.
#[derive(Default)]
struct Open {
    pieces: Vec<(f64, f64)>,
    next: Vec<(f64, f64)>,
}

impl Open {
    /// The whole edge.
    fn reset(&mut self) {
        self.pieces.clear();
        self.pieces.push((0.0, 1.0));
    }

    /// Takes `cut` away; whether nothing is left.
    fn remove(&mut self, cut: &Cut) -> bool {
        self.next.clear();
        for &(t0, t1) in &self.pieces {
            if cut.hi <= t0 || cut.lo >= t1 {
                self.next.push((t0, t1));
                continue;
            }
            if cut.lo - t0 > MIN_PIECE {
                self.next.push((t0, cut.lo));
            }
            if t1 - cut.hi > MIN_PIECE {
                self.next.push((cut.hi, t1));
            }
        }
        std::mem::swap(&mut self.pieces, &mut self.next);
        self.pieces.is_empty()
    }

    fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }
}

/// The canonical edge lines of a face (a point on the line, its direction, the sign that makes it
/// positive inside the face, the edge; see [`Outline::cuts`]) at the ends a, b of a rim edge,
/// and whether the rim edge lies wholly on the outside of one of them.
fn edge_values(edges: &[(DVec2, DVec2, f64, End); 3], a: DVec2, b: DVec2) -> ([(f64, f64); 3], bool) {
    let mut g = [(0.0, 0.0); 3];
    let mut outside = false;
    for (c, &(vi, d, sign, _)) in edges.iter().enumerate() {
        let (g0, g1) = (cross(d, a - vi), cross(d, b - vi));
        g[c] = (g0, g1);
        // Most candidates miss: decide that without a branch per edge.
        outside |= (sign * g0 <= 0.0) & (sign * g1 <= 0.0);
    }
    (g, outside)
}

/// The cut of a rim edge by a face from the face's edge lines at its ends ([`edge_values`]), and whether there
/// is one (`lo < hi`).
///
/// Each edge line the rim edge crosses bounds the cut: from below where the edge enters the face
/// (f0 ≤ 0 < f1), from above where it leaves; the first of equal bounds wins. Written with
/// selects rather than branches: which way an edge goes is unpredictable.
fn cut_of(g: &[(f64, f64); 3], edges: &[(DVec2, DVec2, f64, End); 3], rim: u32) -> (Cut, bool) {
    let (mut lo, mut hi) = (0.0, 1.0);
    // Which edge bounds each end (3: none).
    let (mut end_lo, mut end_hi) = (3, 3);
    for (c, (&(g0, g1), &(_, _, sign, _))) in g.iter().zip(edges).enumerate() {
        let (f0, f1) = (sign * g0, sign * g1);
        let crosses = !(f0 > 0.0 && f1 > 0.0);
        let t = g0 / (g0 - g1);
        let leaves = f0 > 0.0;
        let (upper, lower) = (crosses & leaves & (t < hi), crosses & !leaves & (t > lo));
        hi = if upper { t } else { hi };
        end_hi = if upper { c } else { end_hi };
        lo = if lower { t } else { lo };
        end_lo = if lower { c } else { end_lo };
    }
    let end = |c: usize| edges.get(c).map_or(End::Vertex(u32::MAX), |e| e.3);
    (Cut { rim, lo, hi, end_lo: end(end_lo), end_hi: end(end_hi) }, lo < hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::test_meshes::{clustered, posed_open_body, posed_render_mesh};

    /// Everything an `Outline` holds, bit for bit.
    fn same_outline(a: &Outline, b: &Outline) -> bool {
        let bits = |v: &[DVec2]| v.iter().flat_map(|p| [p.x.to_bits(), p.y.to_bits()]).collect::<Vec<_>>();
        let piece = |p: &Piece| (p.a, p.b, p.t0.to_bits(), p.t1.to_bits(), p.end0, p.end1);
        (a.x0, a.y0, a.w, a.h) == (b.x0, b.y0, b.w, b.h)
            && bits(&a.projected) == bits(&b.projected)
            && a.pieces.iter().map(piece).eq(b.pieces.iter().map(piece))
            && a.covered == b.covered
            && a.nearest_d2.iter().map(|d| d.to_bits()).eq(b.nearest_d2.iter().map(|d| d.to_bits()))
            && a.nearest == b.nearest
    }

    #[test]
    fn the_pair_search_reproduces_the_reference_bit_for_bit() {
        use crate::body::{BodyModel, BodyParams, POSE_NAMES, Vertices, decimate::decimate, named_pose};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        let model = BodyModel::load(&path).expect("the open body model is in the repository");
        let (w, h) = (160, 90);
        // A small deterministic generator (xorshift) for poses, places and cameras.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for cell_m in [0.08, 0.045] {
            let render = decimate(&model, cell_m);
            let mesh = MeshEdges::new(&render.faces);
            let mut rims = 0;
            let (hints, mut hinted_edges) = (RimHints::default(), 0);
            for n in 0..12 {
                let mut pose = named_pose(POSE_NAMES[n % POSE_NAMES.len()]).expect("a named pose");
                pose[0] = std::f64::consts::PI;
                for p in pose.iter_mut() {
                    *p += 0.4 * (uniform() - 0.5);
                }
                let transl = DVec3::new(2.0 * uniform() - 1.0, uniform() - 0.5, 3.0 + 3.0 * uniform());
                let params = BodyParams { betas: &[], pose: &pose, scale: 1.0, transl };
                let vertices = model.forward(&params, Vertices::Subset(&render.vertices)).vertices;
                let f = 60.0 + 40.0 * uniform();
                let k = Intrinsics { fx: f, fy: f, cx: 80.0 + uniform(), cy: 45.0 + uniform() };
                let sigma = [1.0, 0.5, 2.0][n % 3];
                let new = Outline::new(&vertices, &mesh, &k, w, h, sigma, None);
                let reference =
                    Outline::with_search(&vertices, &mesh, &k, w, h, sigma, None, Outline::cuts_reference);
                assert!(same_outline(&new, &reference), "{cell_m} m cells, pose {n}");
                // With the hints of the pose before (a stale body, mostly wrong), then with its own
                // (every covered edge's face right): the same outline.
                for _ in 0..2 {
                    let hinted = Outline::new(&vertices, &mesh, &k, w, h, sigma, Some(&hints));
                    assert!(same_outline(&hinted, &reference), "hinted: {cell_m} m cells, pose {n}");
                }
                hinted_edges += hints.0.lock().expect("not poisoned").len();
                rims += new.pieces.len();
            }
            assert!(rims > 12 * 50, "{rims} outline pieces");
            assert!(hinted_edges > 12 * 50, "{hinted_edges} covered rim edges hinted");
        }
    }

    /// Microseconds per outline with this pair search (without hints and with those of the same
    /// body 1 mm away, as in a fit) and with the reference one, on the fit's render mesh, the open body and a ~2 200-triangle clustering of it (160 × 90, f = 78 px,
    /// 4 m, σ = 1 px²).
    /// `cargo test --release --lib render::outline::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn timing() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let coarse = clustered(&vertices, &faces, 0.04);
        let (render_vertices, render_faces, _) = posed_render_mesh();
        for (name, (vertices, faces)) in [
            ("render mesh", (render_vertices, render_faces)),
            ("open body", (vertices, faces)),
            ("clustered", coarse),
        ] {
            let mesh = MeshEdges::new(&faces);
            let runs = if name == "render mesh" { 3000 } else { 300 };
            // The outline alone with this pair search and with the reference one, interleaved
            // so that both see the same load on the machine.
            let mut searches = [Vec::new(), Vec::new()];
            for _ in 0..runs {
                for (n, search) in [Outline::cuts as Search, Outline::cuts_reference].into_iter().enumerate()
                {
                    let start = std::time::Instant::now();
                    let outline = Outline::with_search(&vertices, &mesh, &k, w, h, 1.0, None, search);
                    searches[n].push(start.elapsed().as_secs_f64() * 1e6);
                    std::hint::black_box(outline);
                }
            }
            // As in a fit's iterations: the hints of the same body a moment before (1 mm away).
            let hints = RimHints::default();
            let nudged: Vec<DVec3> = vertices.iter().map(|&v| v + DVec3::new(1e-3, 0.0, 0.0)).collect();
            let mut hinted = Vec::new();
            for n in 0..runs {
                let body = if n % 2 == 0 { &vertices } else { &nudged };
                let start = std::time::Instant::now();
                let outline = Outline::new(body, &mesh, &k, w, h, 1.0, Some(&hints));
                hinted.push(start.elapsed().as_secs_f64() * 1e6);
                std::hint::black_box(outline);
            }
            let [new_times, reference_times] = searches;
            let [new, reference, hinted] = [new_times, reference_times, hinted].map(|mut t| {
                t.sort_by(f64::total_cmp);
                t[t.len() / 2]
            });
            println!(
                "{name}: outline {new:.0} us, {hinted:.0} us with the hints of a body 1 mm away; with the \
                 reference pair search {reference:.0} us (medians)"
            );
        }
    }
}
