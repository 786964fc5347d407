//! The edge table of a triangle mesh: every edge once, with the triangles on it and which way each
//! runs along it. The outline ([`super::outline`]) reads it to tell rim edges (the surface folds
//! away from the camera there) from interior ones; it depends on the topology only, so a fit
//! builds it once per mesh.

/// The edges of a triangle mesh and the triangles on each, built once per mesh (the topology does
/// not change while the vertices move).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MeshEdges {
    pub(super) faces: Vec<[u32; 3]>,
    /// [E] vertex pairs (i < j).
    pub(super) edges: Vec<[u32; 2]>,
    /// [E + 1] offsets into `incidences`.
    pub(super) start: Vec<u32>,
    /// Per edge: (face, whether the face runs along it from i to j).
    pub(super) incidences: Vec<(u32, bool)>,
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
