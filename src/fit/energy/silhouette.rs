//! E_silhouette = λ / N · Σ_{pixels p not excluded} (α(p) − Ω(p))²: for one person in one frame,
//! their soft rendered silhouette α against their observed mask Ω on the working grid.
//!
//! **The soft silhouette.** α(p) = S(δ(p) · d(p)² / σ), S the logistic sigmoid, where d(p) is the
//! distance in pixels from the pixel centre to the outline of the union of the body's projected
//! triangles and δ = +1 inside that union, −1 outside. This is SoftRas's per-triangle
//! D = S(δ d² / σ) applied to the silhouette polygon as one shape instead of to each triangle:
//! for a single triangle the two are the same. SoftRas's aggregate α = 1 − Π_k (1 − D_k) over
//! every triangle depends on how finely the body is meshed: outside the outline hundreds of small
//! triangles each add a little coverage and inside it every triangle edge is a dip. On the open
//! body (26 692 triangles) at 1/8 resolution with σ = 1 px² its α > ½ region is ~2 px fatter all
//! round than the body (IoU 0.39 with the hard silhouette; 0.44 on a 2 600-triangle decimation),
//! which the fit would pay for by shrinking the person or pushing them away. The outline's own
//! distance has neither problem: α = ½ exactly on the hard silhouette's boundary whatever the mesh.
//!
//! **Units and σ.** Pixels of the working grid; σ (`sigma_px2`) in px², default
//! [`DEFAULT_SIGMA_PX2`] = 1: α goes from 0.27 to 0.73 across the outline ±1 px, so the term has a
//! gradient a few pixels either side of it. The reference uses pytorch3d's default σ = 1e-4 in
//! squared NDC units (NDC ±1 over the shorter side), which at 1/8 resolution is 0.2 px², and
//! aggregates only the 4 nearest faces within a 0.2-px blur radius: a nearly hard silhouette with
//! almost no gradient. Beyond d² = 9σ the sigmoid is cut off (α exactly 0 or 1, no gradient) and
//! rescaled, α = (S − S(−9)) / (1 − 2 S(−9)), so that the value stays continuous at the cut.
//!
//! **Occlusion.** The caller decides which pixels are `excluded`: as in the reference, people are
//! ordered by their current camera depth and each person's term ignores the pixels of nearer
//! people's *observed* masks. `normaliser` is N = (count of not-excluded pixels) + 1, as the
//! reference's Σ(1 − acc) + 1, i.e. nearly the whole grid.
//!
//! **The outline.** Its points lie on triangle edges, but not on an edge whose two triangles lie
//! on opposite sides of it in the image (the surface goes on across it); the remaining "rim" and
//! open edges are clipped against every other triangle, and what no triangle's interior covers is
//! the outline, as pieces of edges ending at a mesh vertex or where another triangle's edge crosses.
//! d(p) is the distance to the nearest piece: to its interior or to one of its ends, and the
//! gradient flows through that feature's vertices (two for an edge, one for a vertex, four for a
//! crossing) and the pinhole projection u = fx·x/z + cx, v = fy·y/z + cy. The sign comes from a
//! hard coverage pass over the pixel centres (closed triangles, as `crate::raster`). Triangles
//! with a vertex closer than [`crate::raster::NEAR_M`] are left out, as in the hard raster. The
//! term is continuous in the vertices (α = ½ on both sides of the outline) and differentiable
//! except where two features are equally near.
//!
//! **Cost.** Per call: one pass over the triangles (projected area, coverage of the pixel centres
//! in their boxes), one over the edges (rims), the (rim edge, triangle) pairs whose boxes overlap
//! (a grid of the triangles on the window's pixels; nearest triangle first, and a rim edge stops
//! at the first triangle that leaves nothing of it, which covers about half the tests on a body),
//! and the pixels within 3√σ of the outline; pixels outside the body's box cost one count. It
//! grows with the triangles, about 0.16 µs each on the project's 2-core Xeon for the fit's 8-cm
//! render mesh 35 px tall (see the ignored `timing` test), so the fit wants a decimated render
//! mesh, not the full body. With a hard mask the energy places the outline only to within the
//! mask's pixel.

use glam::{DVec2, DVec3};

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Term};
use crate::raster::NEAR_M;
use crate::video::Intrinsics;

/// The default softness σ, px² (see the module documentation).
pub const DEFAULT_SIGMA_PX2: f64 = 1.0;

/// The sigmoid is cut off at |d²/σ| = CUTOFF: S(−9) ≈ 1.2e-4.
const CUTOFF: f64 = 9.0;

/// Outline pieces shorter than this fraction of their edge are dropped: they are the points where
/// two triangles that share an edge meet across a rim, covered on both sides.
const MIN_PIECE: f64 = 1e-12;

/// The edges of a triangle mesh and the triangles on each, built once per mesh (the topology does
/// not change while the vertices move).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MeshEdges {
    faces: Vec<[u32; 3]>,
    /// [E] vertex pairs (i < j).
    edges: Vec<[u32; 2]>,
    /// [E + 1] offsets into `incidences`.
    start: Vec<u32>,
    /// Per edge: (face, whether the face runs along it from i to j).
    incidences: Vec<(u32, bool)>,
}

impl MeshEdges {
    /// Builds the edge table of `faces` (triangles as vertex indices; either winding).
    pub fn new(faces: &[[u32; 3]]) -> Self {
        let mut half: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(3 * faces.len());
        for (f, face) in faces.iter().enumerate() {
            for c in 0..3 {
                let (p, q) = (face[c], face[(c + 1) % 3]);
                if p != q {
                    half.push((p.min(q), p.max(q), f as u32, p < q));
                }
            }
        }
        half.sort_unstable();
        let mut edges = Vec::new();
        let mut start = Vec::new();
        let mut incidences = Vec::with_capacity(half.len());
        for (n, &(i, j, f, forward)) in half.iter().enumerate() {
            if n == 0 || (half[n - 1].0, half[n - 1].1) != (i, j) {
                edges.push([i, j]);
                start.push(incidences.len() as u32);
            }
            incidences.push((f, forward));
        }
        start.push(incidences.len() as u32);
        Self { faces: faces.to_vec(), edges, start, incidences }
    }

    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    pub fn num_edges(&self) -> usize {
        self.edges.len()
    }
}

/// Where an outline piece ends.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    /// At a mesh vertex.
    Vertex(u32),
    /// Where the line through these two vertices (an edge of another triangle) crosses.
    Crossing(u32, u32),
}

/// A piece of the outline: the part t ∈ [t0, t1] of the edge from vertex `a` to vertex `b`.
#[derive(Debug, Clone, Copy)]
struct Piece {
    a: u32,
    b: u32,
    t0: f64,
    t1: f64,
    end0: End,
    end1: End,
}

/// Which part of a piece a pixel is nearest to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Feature {
    Start,
    Interior,
    End,
}

/// The soft silhouette's ingredients on a window of the grid (the body's bounding box grown by
/// the sigmoid's reach, clipped to the grid).
struct Outline {
    /// [V] projected vertices, px (NaN closer than `NEAR_M`).
    projected: Vec<DVec2>,
    pieces: Vec<Piece>,
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
    /// [h, w] hard coverage of the pixel centres.
    covered: Vec<bool>,
    /// [h, w] squared distance to the nearest piece, px² (∞ beyond the reach).
    nearest_d2: Vec<f64>,
    /// [h, w] index of that piece.
    nearest: Vec<u32>,
}

/// A search for the (rim edge, face) overlaps.
type Search = fn(&Outline, &MeshEdges, &[Face], &[Rim]) -> (Vec<Cut>, Vec<bool>);

/// A face that takes part (all three vertices in front, non-zero projected area, near the grid):
/// the sign of its projected area and the window pixels its bounding box touches (inclusive).
#[derive(Debug, Clone, Copy)]
struct Face {
    orientation: i8,
    cells: [u32; 4],
}

/// A rim or open edge: its vertices, bounding box and the window pixels that box touches.
#[derive(Debug, Clone, Copy)]
struct Rim {
    i: u32,
    j: u32,
    lo: DVec2,
    hi: DVec2,
    cells: [u32; 4],
}

/// A rim edge in a cell of the reference search's grid, with its box.
/// The term in the fit's registry: every `silhouette_frame_stride`-th video frame, people whose
/// mask covers enough of the working grid, the masks of nearer people excluded.
pub struct Silhouette;

impl Term for Silhouette {
    fn name(&self) -> &'static str {
        "silhouette"
    }
    fn default_weight(&self) -> f64 {
        0.1
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "the soft silhouette is a sigmoid of the distance to the outline of the union of triangles (not SoftRas' product over faces), edges about a pixel wide, drawn from a coarser mesh on every third frame with its weight tripled",
        ]
    }
}

impl PersonFrameTerm for Silhouette {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let problem = at.problem;
        let config = problem.config;
        let (Some(kg), Some((gw, gh))) = (&problem.k_grid, problem.grid) else {
            return;
        };
        let stride = config.silhouette_frame_stride.max(1);
        let Some(target) = &problem.people[at.person].silhouettes[at.index] else {
            return;
        };
        if !at.frame.is_multiple_of(stride)
            || (target.count() as f64) < config.silhouette_min_area * (gw * gh) as f64
        {
            return;
        }
        let excluded = problem.nearer_masks(at.x, at.person, at.index, gw * gh);
        let normaliser = excluded.iter().filter(|&&e| !e).count() as f64 + 1.0;
        *value += energy(
            &at.body.vertices,
            &problem.subset.outline,
            kg,
            gw,
            gh,
            &target.to_bools(),
            &excluded,
            normaliser,
            config.silhouette_sigma_px2,
            weight * stride as f64,
            grad.vertices,
        );
    }
}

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
    corners: [u32; 3],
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

/// ⌊x⌋ and ⌈x⌉ as integers, saturating (the library's `floor` is a libm call on baseline x86-64).
fn floor_i(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

fn ceil_i(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x { t + 1 } else { t }
}

/// The pixels of `0..n` whose centres lie in [lo, hi] (offset by `origin`), as a half-open range.
fn centres(lo: f64, hi: f64, origin: usize, n: usize) -> std::ops::Range<usize> {
    let first = ceil_i(lo - 0.5 - origin as f64).max(0);
    let last = floor_i(hi - 0.5 - origin as f64).min(n as i64 - 1);
    if first > last { 0..0 } else { first as usize..last as usize + 1 }
}

fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The vector r with u · r = cross(u, v).
fn rot(v: DVec2) -> DVec2 {
    DVec2::new(v.y, -v.x)
}

impl Outline {
    fn new(
        vertices: &[DVec3],
        mesh: &MeshEdges,
        k: &Intrinsics,
        width: usize,
        height: usize,
        sigma: f64,
    ) -> Self {
        Self::with_search(vertices, mesh, k, width, height, sigma, Self::cuts)
    }

    /// [`Outline::new`] with the (rim edge, face) pair search given (tests compare searches).
    fn with_search(
        vertices: &[DVec3],
        mesh: &MeshEdges,
        k: &Intrinsics,
        width: usize,
        height: usize,
        sigma: f64,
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
            let (cuts, covered) = search(&outline, mesh, &faces, &rims);
            outline.clip(&rims, &cuts, &covered);
            outline.stamp(reach);
        }
        outline
    }

    fn vertex(&self, i: u32) -> DVec2 {
        self.projected[i as usize]
    }

    /// The window pixels touched by the box [lo, hi] (clamped to the window), inclusive.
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
        let mut faces = vec![Face { orientation: 0, cells: [0; 4] }; mesh.faces.len()];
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
            *out = Face { orientation: if area > 0.0 { 1 } else { -1 }, cells: self.cells(lo, hi) };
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
                rims.push(Rim { i, j, lo, hi, cells: self.cells(lo, hi) });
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
    fn cuts(&self, mesh: &MeshEdges, faces: &[Face], rims: &[Rim]) -> (Vec<Cut>, Vec<bool>) {
        // A rim edge and a face whose boxes overlap share a block of cells; the pair is taken in
        // the first of them, (max of the first columns, max of the first rows). So each cell
        // lists its faces in four groups, by whether the face's box starts in the cell's column
        // and row: [row only, both, column only, neither]. A rim edge reads them all in its own
        // first cell, the first two along its first column, the middle two along its first row,
        // and only "both" elsewhere: it meets each face once.
        let group = |cells: &[u32; 4], x: usize, y: usize| {
            let (column, row) = (x == cells[0] as usize, y == cells[1] as usize);
            match (column, row) {
                (false, true) => 0,
                (true, true) => 1,
                (true, false) => 2,
                (false, false) => 3,
            }
        };
        // Only faces whose boxes meet the rim edges' can cut them.
        let (mut rlo, mut rhi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for rim in rims {
            rlo = rlo.min(rim.lo);
            rhi = rhi.max(rim.hi);
        }
        let mut active: Vec<Lines> = Vec::new();
        let cells = self.w * self.h;
        let mut start = vec![0u32; 4 * cells + 1];
        for (f, face) in faces.iter().enumerate() {
            if face.orientation == 0 {
                continue;
            }
            let corners = mesh.faces[f];
            let v = corners.map(|i| self.vertex(i));
            let (lo, hi) = (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]));
            if hi.x < rlo.x || hi.y < rlo.y || lo.x > rhi.x || lo.y > rhi.y {
                continue;
            }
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
            let [x0, y0, x1, y1] = face.cells.map(|c| c as usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    start[4 * (y * self.w + x) + group(&face.cells, x, y) + 1] += 1;
                }
            }
            let centre = (v[0] + v[1] + v[2]) / 3.0;
            active.push(Lines { lo, hi, centre, face: f as u32, corners, cells: face.cells, edges });
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut fill = start.clone();
        // The boxes go in the cells themselves: the faces' lines are read only for the few that
        // overlap.
        let mut in_cell = vec![(DVec2::ZERO, DVec2::ZERO, 0u32); start[4 * cells] as usize];
        for (n, lines) in active.iter().enumerate() {
            let [x0, y0, x1, y1] = lines.cells.map(|c| c as usize);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let at = &mut fill[4 * (y * self.w + x) + group(&lines.cells, x, y)];
                    in_cell[*at as usize] = (lines.lo, lines.hi, n as u32);
                    *at += 1;
                }
            }
        }

        let mut cuts = Vec::with_capacity(4 * rims.len());
        let mut dead = vec![false; rims.len()];
        let mut hits = vec![0u32; active.len()];
        let mut found: Vec<(u32, Cut)> = Vec::new();
        // What is left of the current edge: (t0, t1) pieces.
        let mut open: Vec<(f64, f64)> = Vec::new();
        let mut next: Vec<(f64, f64)> = Vec::new();
        for (r, rim) in rims.iter().enumerate() {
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
            open.clear();
            open.push((0.0, 1.0));
            for &m in &hits[..n] {
                let face = &active[m as usize];
                // An edge of this face (one branch for both tests: most candidates fail one).
                let own = face.corners.contains(&rim.i) & face.corners.contains(&rim.j);
                let (g, outside) = edge_values(&face.edges, a, b);
                if own | outside {
                    continue;
                }
                let (cut, true) = cut_of(&g, &face.edges, r as u32) else {
                    continue;
                };
                found.push((face.face, cut));
                // What is left of the edge, as `clip` computes it.
                next.clear();
                for &(t0, t1) in &open {
                    if cut.hi <= t0 || cut.lo >= t1 {
                        next.push((t0, t1));
                        continue;
                    }
                    if cut.lo - t0 > MIN_PIECE {
                        next.push((t0, cut.lo));
                    }
                    if t1 - cut.hi > MIN_PIECE {
                        next.push((cut.hi, t1));
                    }
                }
                std::mem::swap(&mut open, &mut next);
                if open.is_empty() {
                    break;
                }
            }
            if open.is_empty() {
                dead[r] = true;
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
        (cuts, dead)
    }

    /// The previous pair search, kept as the reference that `cuts` must reproduce exactly.
    #[cfg(test)]
    fn cuts_reference(&self, mesh: &MeshEdges, faces: &[Face], rims: &[Rim]) -> (Vec<Cut>, Vec<bool>) {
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

    /// For every window pixel within the reach of a piece, the nearest piece and its distance.
    fn stamp(&mut self, reach: f64) {
        let limit = reach * reach;
        let (x0, y0) = (self.x0 as f64 + 0.5, self.y0 as f64 + 0.5);
        for (n, piece) in self.pieces.iter().enumerate() {
            let (a, b) = (self.vertex(piece.a), self.vertex(piece.b));
            let e = b - a;
            let (p0, p1) = (a + piece.t0 * e, a + piece.t1 * e);
            let (lo, hi) = (p0.min(p1), p0.max(p1));
            let xs = centres(lo.x - reach, hi.x + reach, self.x0, self.w);
            // The nearest point of the piece is a + τ e with τ clamped to [t0, t1].
            let inverse = if e.length_squared() > 0.0 { e / e.length_squared() } else { DVec2::ZERO };
            for py in centres(lo.y - reach, hi.y + reach, self.y0, self.h) {
                let y = y0 + py as f64;
                let row = py * self.w;
                for px in xs.clone() {
                    let p = DVec2::new(x0 + px as f64, y);
                    let tau = (p - a).dot(inverse).clamp(piece.t0, piece.t1);
                    let d2 = (p - a - tau * e).length_squared();
                    let slot = row + px;
                    if d2 < limit && d2 < self.nearest_d2[slot] {
                        self.nearest_d2[slot] = d2;
                        self.nearest[slot] = n as u32;
                    }
                }
            }
        }
    }

    /// Adds dL/d(projected feature) · (the feature's derivative) for pixel `p` nearest to
    /// `piece`, given g2 = dL/d(d²), to the 2-D vertex gradients through `add`.
    fn backward(&self, p: DVec2, piece: &Piece, g2: f64, add: &mut impl FnMut(u32, DVec2)) {
        let (a, b) = (self.vertex(piece.a), self.vertex(piece.b));
        let (_, feature) = distance(p, a, b, piece.t0, piece.t1);
        let (t, end) = match feature {
            Feature::Start => (piece.t0, piece.end0),
            Feature::End => (piece.t1, piece.end1),
            Feature::Interior => {
                // d² = cross(e, p − a)² / |e|².
                let e = b - a;
                let l = e.length_squared();
                let c = cross(e, p - a);
                let k = 2.0 * c / l;
                let q = 2.0 * c * c / (l * l);
                add(piece.a, g2 * (k * rot(b - p) + q * e));
                add(piece.b, g2 * (k * rot(p - a) - q * e));
                return;
            }
        };
        match end {
            End::Vertex(v) => add(v, g2 * 2.0 * (self.vertex(v) - p)),
            End::Crossing(ci, di) => {
                // X = a + t e1 on the line through c, d; dL/dX = g. See the derivation in
                // `crossing_gradient`.
                let (c, d) = (self.vertex(ci), self.vertex(di));
                let e1 = b - a;
                let x = a + t * e1;
                let g = g2 * 2.0 * (x - p);
                let [da, db, dc, dd] = crossing_gradient(a, b, c, d, t, g);
                add(piece.a, da);
                add(piece.b, db);
                add(ci, dc);
                add(di, dd);
            }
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

/// The squared distance from `p` to the part t ∈ [t0, t1] of the segment a → b, and which
/// feature is nearest.
fn distance(p: DVec2, a: DVec2, b: DVec2, t0: f64, t1: f64) -> (f64, Feature) {
    let e = b - a;
    let l = e.length_squared();
    if l < 1e-300 {
        return ((p - a).length_squared(), Feature::Start);
    }
    let tau = (p - a).dot(e) / l;
    if tau <= t0 {
        ((p - (a + t0 * e)).length_squared(), Feature::Start)
    } else if tau >= t1 {
        ((p - (a + t1 * e)).length_squared(), Feature::End)
    } else {
        let c = cross(e, p - a);
        (c * c / l, Feature::Interior)
    }
}

/// dL/d(a, b, c, d) for the crossing X = a + t(b − a) of the lines a b and c d, given g = dL/dX.
///
/// t = cross(c − a, e2) / D with e1 = b − a, e2 = d − c, D = cross(e1, e2). With
/// cross(u, v) = u · rot(v) and γ = g · e1 / D:
/// dL/da = (1 − t)(g − γ rot e2), dL/db = t (g − γ rot e2), dL/dc = γ rot(d − X),
/// dL/dd = γ rot(X − c). Moving line c d slides X along a b and vice versa; the four sum to g.
fn crossing_gradient(a: DVec2, b: DVec2, c: DVec2, d: DVec2, t: f64, g: DVec2) -> [DVec2; 4] {
    let (e1, e2) = (b - a, d - c);
    let denominator = cross(e1, e2);
    if denominator == 0.0 {
        // Parallel lines do not cross; the piece's end cannot have come from here.
        return [(1.0 - t) * g, t * g, DVec2::ZERO, DVec2::ZERO];
    }
    let x = a + t * e1;
    let gamma = g.dot(e1) / denominator;
    let along = g - gamma * rot(e2);
    [(1.0 - t) * along, t * along, gamma * rot(d - x), gamma * rot(x - c)]
}

/// The cut-off, rescaled sigmoid of x = δ d²/σ and its derivative.
fn soft(x: f64) -> (f64, f64) {
    let floor = 1.0 / (1.0 + CUTOFF.exp());
    let scale = 1.0 / (1.0 - 2.0 * floor);
    if x <= -CUTOFF {
        return (0.0, 0.0);
    }
    if x >= CUTOFF {
        return (1.0, 0.0);
    }
    let s = 1.0 / (1.0 + (-x).exp());
    ((s - floor) * scale, s * (1.0 - s) * scale)
}

/// The soft silhouette α of a mesh on the `width` × `height` grid of `k`, row-major, in [0, 1].
pub fn alpha(
    vertices: &[DVec3],
    mesh: &MeshEdges,
    k: &Intrinsics,
    width: usize,
    height: usize,
    sigma_px2: f64,
) -> Vec<f64> {
    let outline = Outline::new(vertices, mesh, k, width, height, sigma_px2);
    let mut out = vec![0.0; width * height];
    for wy in 0..outline.h {
        for wx in 0..outline.w {
            let slot = wy * outline.w + wx;
            let inside = outline.covered[slot];
            let d2 = outline.nearest_d2[slot];
            let value = if d2.is_finite() {
                soft(if inside { d2 } else { -d2 } / sigma_px2).0
            } else if inside {
                1.0
            } else {
                0.0
            };
            out[(outline.y0 + wy) * width + outline.x0 + wx] = value;
        }
    }
    out
}

/// E_silhouette for one person in one frame; adds dE/dV into `d_vertices`.
///
/// `vertices`: \[V\] camera-frame positions, metres; `mesh`: their triangles' edge table; `k`: the
/// intrinsics of the `width` × `height` working grid; `target`: the person's observed mask and
/// `excluded`: pixels the term ignores (nearer people's masks), both [height, width] row-major;
/// `normaliser`: N, the count of not-excluded pixels + 1; `sigma_px2`: σ, px²
/// ([`DEFAULT_SIGMA_PX2`]); `weight`: λ.
///
/// # Panics
/// If `target` or `excluded` is shorter than `width × height`, or `d_vertices` than `vertices`
/// (the caller sizes them; nothing here comes from user input).
#[allow(clippy::too_many_arguments)]
pub fn energy(
    vertices: &[DVec3],
    mesh: &MeshEdges,
    k: &Intrinsics,
    width: usize,
    height: usize,
    target: &[bool],
    excluded: &[bool],
    normaliser: f64,
    sigma_px2: f64,
    weight: f64,
    d_vertices: &mut [DVec3],
) -> f64 {
    let n = width * height;
    let (target, excluded) = (&target[..n], &excluded[..n]);
    let outline = Outline::new(vertices, mesh, k, width, height, sigma_px2);
    // Outside the window α = 0: each not-excluded mask pixel costs 1. Count the whole grid, then
    // take the window's back out as it is visited.
    let mut sum = target.iter().zip(excluded).filter(|&(&t, &x)| t && !x).count() as f64;
    let scale = weight / normaliser;
    let mut add = |i: u32, g: DVec2| {
        let p = vertices[i as usize];
        let iz = 1.0 / p.z;
        let (gu, gv) = (g.x * k.fx * iz, g.y * k.fy * iz);
        d_vertices[i as usize] += DVec3::new(gu, gv, -(gu * p.x + gv * p.y) * iz);
    };
    for wy in 0..outline.h {
        let row = (outline.y0 + wy) * width + outline.x0;
        for wx in 0..outline.w {
            let pixel = row + wx;
            if excluded[pixel] {
                continue;
            }
            let t = if target[pixel] { 1.0 } else { 0.0 };
            sum -= t;
            let slot = wy * outline.w + wx;
            let inside = outline.covered[slot];
            let d2 = outline.nearest_d2[slot];
            if !d2.is_finite() {
                let a = if inside { 1.0 } else { 0.0 };
                sum += (a - t) * (a - t);
                continue;
            }
            let sign = if inside { 1.0 } else { -1.0 };
            let (a, da) = soft(sign * d2 / sigma_px2);
            sum += (a - t) * (a - t);
            let g2 = scale * 2.0 * (a - t) * da * sign / sigma_px2;
            if g2 != 0.0 {
                let p = DVec2::new((outline.x0 + wx) as f64 + 0.5, (outline.y0 + wy) as f64 + 0.5);
                let piece = outline.pieces[outline.nearest[slot] as usize];
                outline.backward(p, &piece, g2, &mut add);
            }
        }
    }
    scale * sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::{Mesh, Raster};

    fn grid(w: usize, h: usize, f: impl Fn(usize, usize) -> bool) -> Vec<bool> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    /// A few tilted triangles at different depths: two sharing an edge (an interior edge), one
    /// folded back over its neighbour (a rim), one crossing the others.
    fn small_mesh() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let vertices = vec![
            DVec3::new(-0.40, -0.30, 2.0),
            DVec3::new(0.35, -0.35, 2.3),
            DVec3::new(0.05, 0.40, 2.1),
            DVec3::new(0.50, 0.30, 2.6),
            DVec3::new(-0.10, -0.50, 1.7),
            DVec3::new(0.20, 0.05, 1.6),
            DVec3::new(-0.55, 0.25, 1.9),
            DVec3::new(0.15, -0.10, 2.2),
        ];
        let faces = vec![[0, 1, 2], [1, 3, 2], [4, 5, 6], [2, 3, 7]];
        (vertices, faces)
    }

    #[test]
    fn gradient_matches_central_differences() {
        let (vertices, faces) = small_mesh();
        let mesh = MeshEdges::new(&faces);
        let k = Intrinsics { fx: 30.0, fy: 31.0, cx: 16.2, cy: 12.4 };
        let (w, h) = (32, 24);
        let target = grid(w, h, |x, y| (x as f64 - 14.0).hypot(y as f64 - 13.0) < 6.5);
        let excluded = grid(w, h, |x, y| (20..24).contains(&x) && y < 12);
        let norm = excluded.iter().filter(|&&x| !x).count() as f64 + 1.0;
        let value =
            |v: &[DVec3], d: &mut [DVec3]| energy(v, &mesh, &k, w, h, &target, &excluded, norm, 1.3, 0.1, d);
        let mut grad = vec![DVec3::ZERO; vertices.len()];
        let e = value(&vertices, &mut grad);
        assert!(e > 0.0);
        // The gradient goes through every kind of feature: edge interiors, vertices, crossings.
        let outline = Outline::new(&vertices, &mesh, &k, w, h, 1.3);
        let mut kinds = [0; 3];
        for (slot, &d2) in outline.nearest_d2.iter().enumerate() {
            if d2.is_finite() {
                let p = DVec2::new(
                    (outline.x0 + slot % outline.w) as f64 + 0.5,
                    (outline.y0 + slot / outline.w) as f64 + 0.5,
                );
                let piece = outline.pieces[outline.nearest[slot] as usize];
                let (a, b) = (outline.vertex(piece.a), outline.vertex(piece.b));
                kinds[match distance(p, a, b, piece.t0, piece.t1).1 {
                    Feature::Interior => 0,
                    Feature::Start => usize::from(matches!(piece.end0, End::Crossing(..))) + 1,
                    Feature::End => usize::from(matches!(piece.end1, End::Crossing(..))) + 1,
                }] += 1;
            }
        }
        assert!(kinds.iter().all(|&n| n > 5), "pixels nearest to an edge, vertex, crossing: {kinds:?}");
        let hstep = 1e-6;
        for i in 0..vertices.len() {
            for c in 0..3 {
                let (mut p, mut m) = (vertices.clone(), vertices.clone());
                p[i][c] += hstep;
                m[i][c] -= hstep;
                let mut scratch = vec![DVec3::ZERO; vertices.len()];
                let numeric = (value(&p, &mut scratch) - value(&m, &mut scratch)) / (2.0 * hstep);
                let analytic = grad[i][c];
                assert!(
                    (analytic - numeric).abs() < 1e-9 + 1e-5 * numeric.abs(),
                    "vertex {i} axis {c}: {analytic} vs {numeric}"
                );
            }
        }
    }

    #[test]
    fn crossing_gradient_matches_central_differences() {
        let (a, b, c, d) =
            (DVec2::new(0.1, 0.2), DVec2::new(3.0, 1.1), DVec2::new(1.0, -1.0), DVec2::new(1.7, 2.5));
        let g = DVec2::new(0.3, -0.7);
        let crossing = |a: DVec2, b: DVec2, c: DVec2, d: DVec2| {
            let t = cross(c - a, d - c) / cross(b - a, d - c);
            a + t * (b - a)
        };
        let t = cross(c - a, d - c) / cross(b - a, d - c);
        let analytic = crossing_gradient(a, b, c, d, t, g);
        let h = 1e-6;
        for (n, point) in analytic.iter().enumerate() {
            for axis in 0..2 {
                let mut plus = [a, b, c, d];
                let mut minus = [a, b, c, d];
                plus[n][axis] += h;
                minus[n][axis] -= h;
                let numeric = (g.dot(crossing(plus[0], plus[1], plus[2], plus[3]))
                    - g.dot(crossing(minus[0], minus[1], minus[2], minus[3])))
                    / (2.0 * h);
                assert!(
                    (point[axis] - numeric).abs() < 1e-8,
                    "point {n} axis {axis}: {} vs {numeric}",
                    point[axis]
                );
            }
        }
    }

    /// A square of side `side_m` facing the camera at z = 2, centred at (x, y).
    fn square(x: f64, y: f64, side_m: f64) -> Vec<DVec3> {
        let r = 0.5 * side_m;
        vec![
            DVec3::new(x - r, y - r, 2.0),
            DVec3::new(x + r, y - r, 2.0),
            DVec3::new(x + r, y + r, 2.0),
            DVec3::new(x - r, y + r, 2.0),
        ]
    }

    const SQUARE: [[u32; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

    fn hard(vertices: &[DVec3], faces: &[[u32; 3]], k: &Intrinsics, w: usize, h: usize) -> Vec<bool> {
        let mut raster = Raster::new(w, h);
        raster.draw(k, &[Mesh { vertices, faces, label: 1 }]);
        raster.label.iter().map(|&l| l != 0).collect()
    }

    #[test]
    fn a_flat_square_is_covered_inside_and_empty_outside() {
        // 80 px per metre at z = 2: the square spans x ∈ [28, 68], y ∈ [16, 56], on pixel borders.
        let (w, h) = (96, 72);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 48.0, cy: 36.0 };
        let vertices = square(0.0, 0.0, 1.0);
        let mesh = MeshEdges::new(&SQUARE);
        let a = alpha(&vertices, &mesh, &k, w, h, 1.0);
        for y in 0..h {
            for x in 0..w {
                // Signed distance of the pixel centre to the square's outline, px (> 0 inside).
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                let inside = (cx - 28.0).min(68.0 - cx).min(cy - 16.0).min(56.0 - cy);
                let value = a[y * w + x];
                if inside > 3.0 {
                    // Including along the diagonal, where SoftRas would dip to 0.75.
                    assert_eq!(value, 1.0, "({x}, {y})");
                } else if inside < -3.0 * 2f64.sqrt() {
                    assert_eq!(value, 0.0, "({x}, {y})");
                } else if inside == 0.5 {
                    assert!((value - soft(0.25).0).abs() < 1e-12, "({x}, {y}): {value}");
                } else if inside == -0.5 && (20.0..52.0).contains(&cy) {
                    assert!((value - soft(-0.25).0).abs() < 1e-12, "({x}, {y}): {value}");
                }
            }
        }
        // Against its own hard rasterisation only the soft band costs; against the same mask
        // three pixels to the side the mismatched strips cost far more.
        let own = hard(&vertices, &SQUARE, &k, w, h);
        let shifted = hard(&square(3.0 / 80.0 * 2.0, 0.0, 1.0), &SQUARE, &k, w, h);
        let none = vec![false; w * h];
        let norm = (w * h) as f64 + 1.0;
        let e = |target: &[bool]| {
            let mut d = vec![DVec3::ZERO; 4];
            energy(&vertices, &mesh, &k, w, h, target, &none, norm, 1.0, 1.0, &mut d) * norm
        };
        let (e_own, e_shifted) = (e(&own), e(&shifted));
        // Per pixel of outline: 2 · ((1 − S(¼))² + (1 − S(9/4))² + …) ≈ 0.40 px.
        assert!(e_own > 0.3 * 160.0 && e_own < 0.45 * 160.0, "{e_own}");
        assert!(e_own < 0.4 * e_shifted, "{e_own} vs {e_shifted}");
    }

    #[test]
    fn gradient_descent_brings_a_square_onto_its_mask() {
        let (w, h) = (64, 48);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 32.0, cy: 24.0 };
        let mesh = MeshEdges::new(&SQUARE);
        let target = hard(&square(0.0, 0.0, 0.5), &SQUARE, &k, w, h);
        let none = vec![false; w * h];
        let norm = (w * h) as f64 + 1.0;
        // Start 3 px right and 2 px up (one pixel is 2.5 cm at z = 2); move the translation only.
        let px = 2.0 / 80.0;
        let mut offset = DVec3::new(3.0 * px, -2.0 * px, 0.0);
        let value = |o: DVec3, d: &mut [DVec3]| {
            energy(&square(o.x, o.y, 0.5), &mesh, &k, w, h, &target, &none, norm, 1.0, 0.1, d)
        };
        let e0 = value(offset, &mut [DVec3::ZERO; 4]);
        let mut step = 0.25 * px;
        for _ in 0..80 {
            let mut d = [DVec3::ZERO; 4];
            value(offset, &mut d);
            let g: DVec3 = d.iter().sum();
            let g = DVec3::new(g.x, g.y, 0.0);
            offset -= step * g / g.length();
            step *= 0.96;
        }
        let e1 = value(offset, &mut [DVec3::ZERO; 4]);
        // A hard mask places an outline only to within its pixel: inside one the energy is nearly
        // flat (2 % lower where the outline runs through pixel centres, where S(d²) is flattest).
        assert!(offset.x.abs() < 0.55 * px && offset.y.abs() < 0.55 * px, "still {} px off", offset / px);
        assert!(e1 < 0.5 * e0, "{e1} vs {e0}");
    }

    #[test]
    fn excluded_pixels_change_nothing_under_the_mesh() {
        let (w, h) = (64, 48);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 32.0, cy: 24.0 };
        // A square on the left, and a small triangle on the right under an excluded block.
        let mut vertices = square(-0.3, 0.0, 0.4);
        vertices.extend([
            DVec3::new(0.40, -0.10, 2.0),
            DVec3::new(0.55, -0.05, 2.2),
            DVec3::new(0.45, 0.10, 1.9),
        ]);
        let with = MeshEdges::new(&[[0, 1, 2], [0, 2, 3], [4, 5, 6]]);
        let without = MeshEdges::new(&SQUARE);
        let excluded = grid(w, h, |x, _| x >= 40);
        let norm = excluded.iter().filter(|&&x| !x).count() as f64 + 1.0;
        let target = grid(w, h, |x, y| (x + y) % 3 != 0);
        let mut other = target.clone();
        for (t, &x) in other.iter_mut().zip(&excluded) {
            if x {
                *t = !*t;
            }
        }
        let run = |mesh: &MeshEdges, target: &[bool]| {
            let mut d = vec![DVec3::ZERO; 7];
            let e = energy(&vertices, mesh, &k, w, h, target, &excluded, norm, 1.0, 0.1, &mut d);
            (e, d)
        };
        let (e, d) = run(&with, &target);
        assert!(e > 0.0 && d[..4].iter().any(|g| g.length() > 0.0));
        assert_eq!(run(&without, &target), (e, d.clone()));
        assert_eq!(run(&with, &other), (e, d.clone()));
        assert!(d[4..].iter().all(|&g| g == DVec3::ZERO));
    }

    #[test]
    fn the_silhouette_does_not_depend_on_how_finely_it_is_meshed() {
        // The square of the test above as 2 triangles and as 2 · 12² (a 13 × 13 vertex lattice).
        let (w, h) = (96, 72);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 48.3, cy: 36.1 };
        let coarse = square(0.0, 0.0, 1.0);
        let n = 12;
        let fine: Vec<DVec3> = (0..=n)
            .flat_map(|j| {
                (0..=n).map(move |i| DVec3::new(i as f64 / n as f64 - 0.5, j as f64 / n as f64 - 0.5, 2.0))
            })
            .collect();
        let at = |i: u32, j: u32| j * (n + 1) + i;
        let faces: Vec<[u32; 3]> = (0..n)
            .flat_map(|j| {
                (0..n).flat_map(move |i| {
                    [[at(i, j), at(i + 1, j), at(i + 1, j + 1)], [at(i, j), at(i + 1, j + 1), at(i, j + 1)]]
                })
            })
            .collect();
        let a = alpha(&coarse, &MeshEdges::new(&SQUARE), &k, w, h, 1.0);
        let b = alpha(&fine, &MeshEdges::new(&faces), &k, w, h, 1.0);
        let worst = a.iter().zip(&b).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "{worst}");
        assert!(a.iter().any(|&v| v > 0.1 && v < 0.9));
    }

    #[test]
    fn gradient_matches_central_differences_on_a_coarse_body() {
        // A clustered open body (non-manifold edges, open edges, folds), 200 px tall so that the
        // run is quick, against a mask one pixel up: the largest gradient entries.
        let (vertices, faces, _) = posed_open_body();
        let (vertices, faces) = clustered(&vertices, &faces, 0.08);
        let mesh = MeshEdges::new(&faces);
        let k = Intrinsics { fx: 160.0, fy: 160.0, cx: 40.0, cy: 60.0 };
        let (w, h) = (80, 120);
        let covered = hard(&vertices, &faces, &k, w, h);
        let target: Vec<bool> = (0..w * h).map(|i| i + w < w * h && covered[i + w]).collect();
        let none = vec![false; w * h];
        let value =
            |v: &[DVec3], d: &mut [DVec3]| energy(v, &mesh, &k, w, h, &target, &none, 1e3, 1.0, 1.0, d);
        let mut grad = vec![DVec3::ZERO; vertices.len()];
        value(&vertices, &mut grad);
        let mut entries: Vec<(usize, usize)> =
            (0..vertices.len()).flat_map(|i| (0..3).map(move |c| (i, c))).collect();
        entries.sort_by(|&(i, c), &(j, d)| grad[j][d].abs().total_cmp(&grad[i][c].abs()));
        let hstep = 1e-6;
        let mut scratch = vec![DVec3::ZERO; vertices.len()];
        for &(i, c) in &entries[..40] {
            let (mut p, mut m) = (vertices.clone(), vertices.clone());
            p[i][c] += hstep;
            m[i][c] -= hstep;
            let numeric = (value(&p, &mut scratch) - value(&m, &mut scratch)) / (2.0 * hstep);
            let analytic = grad[i][c];
            assert!(
                (analytic - numeric).abs() < 1e-9 + 1e-5 * numeric.abs(),
                "vertex {i} axis {c}: {analytic} vs {numeric}"
            );
        }
    }

    /// The open body in a walking pose, facing the camera 4 m away, on a 160 × 90 grid.
    fn posed_open_body() -> (Vec<DVec3>, Vec<[u32; 3]>, Intrinsics) {
        use crate::body::{BodyModel, BodyParams, Vertices, named_pose};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        let model = BodyModel::load(&path).expect("the open body model is in the repository");
        let mut pose = named_pose("walk").expect("a named pose");
        pose[0] = std::f64::consts::PI;
        let params = BodyParams { betas: &[], pose: &pose, scale: 1.0, transl: DVec3::new(0.1, 0.2, 4.0) };
        let body = model.forward(&params, Vertices::All);
        (body.vertices, model.faces.clone(), Intrinsics { fx: 78.0, fy: 78.0, cx: 80.0, cy: 45.0 })
    }

    #[test]
    fn the_open_body_agrees_with_its_hard_raster() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let mesh = MeshEdges::new(&faces);
        let covered = hard(&vertices, &faces, &k, w, h);
        let a = alpha(&vertices, &mesh, &k, w, h, DEFAULT_SIGMA_PX2);
        let both = covered.iter().zip(&a).filter(|&(&c, &a)| c && a > 0.5).count();
        let either = covered.iter().zip(&a).filter(|&(&c, &a)| c || a > 0.5).count();
        assert!(both > 100, "{both} pixels");
        let iou = both as f64 / either as f64;
        assert!(iou > 0.9, "IoU {iou}");
        // Against the mask one pixel to the left: a finite energy, a finite and non-zero gradient.
        let target: Vec<bool> = (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect();
        let none = vec![false; w * h];
        let mut d = vec![DVec3::ZERO; vertices.len()];
        let e = energy(&vertices, &mesh, &k, w, h, &target, &none, (w * h) as f64 + 1.0, 1.0, 0.1, &mut d);
        assert!(e.is_finite() && e > 0.0, "{e}");
        assert!(d.iter().all(|g| g.is_finite()));
        // The body is too far right: the gradient moves it left (−x).
        let g: DVec3 = d.iter().sum();
        assert!(g.x > 0.0 && g.x.abs() > 3.0 * g.y.abs(), "{g}");
    }

    /// Vertex clustering on a grid of `cell_m` (centroids; collapsed and repeated faces dropped):
    /// a coarse stand-in for the fit's decimated render mesh.
    fn clustered(vertices: &[DVec3], faces: &[[u32; 3]], cell_m: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        use std::collections::{HashMap, HashSet};
        let mut index = HashMap::new();
        let mut sums: Vec<(DVec3, f64)> = Vec::new();
        let of: Vec<u32> = vertices
            .iter()
            .map(|&v| {
                let key = (v / cell_m).floor().as_i64vec3().to_array();
                let id = *index.entry(key).or_insert_with(|| {
                    sums.push((DVec3::ZERO, 0.0));
                    sums.len() as u32 - 1
                });
                sums[id as usize].0 += v;
                sums[id as usize].1 += 1.0;
                id
            })
            .collect();
        let mut seen = HashSet::new();
        let faces = faces
            .iter()
            .map(|f| f.map(|v| of[v as usize]))
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .filter(|f| {
                let mut key = *f;
                key.sort_unstable();
                seen.insert(key)
            })
            .collect();
        (sums.iter().map(|&(s, n)| s / n).collect(), faces)
    }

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
                let sigma = [DEFAULT_SIGMA_PX2, 0.5, 2.0][n % 3];
                let new = Outline::new(&vertices, &mesh, &k, w, h, sigma);
                let reference =
                    Outline::with_search(&vertices, &mesh, &k, w, h, sigma, Outline::cuts_reference);
                assert!(same_outline(&new, &reference), "{cell_m} m cells, pose {n}");
                rims += new.pieces.len();
            }
            assert!(rims > 12 * 50, "{rims} outline pieces");
        }
    }

    /// The fit's render mesh (`decimate` at 8 cm) in the walking pose at 4 m, and the hard raster
    /// of the full body one pixel to its left as its mask.
    fn posed_render_mesh() -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<bool>) {
        use crate::body::{BodyModel, BodyParams, Vertices, decimate::decimate, named_pose};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        let model = BodyModel::load(&path).expect("the open body model is in the repository");
        let render = decimate(&model, 0.08);
        let mut pose = named_pose("walk").expect("a named pose");
        pose[0] = std::f64::consts::PI;
        let params = BodyParams { betas: &[], pose: &pose, scale: 1.0, transl: DVec3::new(0.1, 0.2, 4.0) };
        let body = model.forward(&params, Vertices::Subset(&render.vertices));
        let (full, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let covered = hard(&full, &faces, &k, w, h);
        let target = (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect();
        (body.vertices, render.faces, target)
    }

    /// Microseconds per call on the fit's render mesh (see `posed_render_mesh`), the open body and
    /// a ~2 200-triangle clustering of it (160 × 90, f = 78 px, 4 m).
    /// `cargo test --release --lib silhouette::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn timing() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let coarse = clustered(&vertices, &faces, 0.04);
        let (render_vertices, render_faces, render_target) = posed_render_mesh();
        for (name, (vertices, faces)) in [
            ("render mesh", (render_vertices, render_faces)),
            ("open body", (vertices, faces)),
            ("clustered", coarse),
        ] {
            let mesh = MeshEdges::new(&faces);
            let covered = hard(&vertices, &faces, &k, w, h);
            let target: Vec<bool> = if name == "render mesh" {
                render_target.clone()
            } else {
                (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect()
            };
            let none = vec![false; w * h];
            let outline = Outline::new(&vertices, &mesh, &k, w, h, DEFAULT_SIGMA_PX2);
            let band = outline.nearest_d2.iter().filter(|d| d.is_finite()).count();
            let mut d = vec![DVec3::ZERO; vertices.len()];
            let mut e = 0.0;
            // Per-call times; the median and the fastest decile resist other work on the machine.
            let mut times: Vec<f64> = (0..if name == "render mesh" { 3000 } else { 300 })
                .map(|_| {
                    let start = std::time::Instant::now();
                    e = energy(
                        &vertices,
                        &mesh,
                        &k,
                        w,
                        h,
                        &target,
                        &none,
                        (w * h) as f64 + 1.0,
                        1.0,
                        0.1,
                        &mut d,
                    );
                    start.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            times.sort_by(f64::total_cmp);
            let (median, fast) = (times[times.len() / 2], times[times.len() / 10]);
            println!(
                "{name}: {} vertices, {} faces, {} edges, {} outline pieces, window {}x{}, {band} band px: \
                 {median:.0} us per call (median; fastest decile {fast:.0} us), E = {e:.3e}",
                vertices.len(),
                faces.len(),
                mesh.num_edges(),
                outline.pieces.len(),
                outline.w,
                outline.h,
            );
            // The outline alone with this pair search and with the reference one, interleaved
            // so that both see the same load on the machine.
            let mut searches = [Vec::new(), Vec::new()];
            for _ in 0..times.len() {
                for (n, search) in [Outline::cuts as Search, Outline::cuts_reference].into_iter().enumerate()
                {
                    let start = std::time::Instant::now();
                    let outline = Outline::with_search(&vertices, &mesh, &k, w, h, DEFAULT_SIGMA_PX2, search);
                    searches[n].push(start.elapsed().as_secs_f64() * 1e6);
                    std::hint::black_box(outline);
                }
            }
            let [new, reference] = searches.map(|mut t| {
                t.sort_by(f64::total_cmp);
                t[t.len() / 2]
            });
            println!("  outline: {new:.0} us; with the reference pair search {reference:.0} us (medians)");
        }
    }
}
