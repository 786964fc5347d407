//! Eigen-decomposition of symmetric 3 × 3 matrices (scatter matrices of points), by cyclic
//! Jacobi rotations: the least-squares plane's normal here and the walkers' floor in
//! `crate::fit::floor`.

use glam::DVec3;

/// The eigenvector of the smallest eigenvalue of a symmetric 3 × 3 matrix, by cyclic Jacobi
/// rotations (exact to rounding in a few sweeps for 3 × 3; robust when eigenvalues coincide or
/// the matrix is singular, as for points exactly on a plane).
pub(crate) fn smallest_eigenvector(a: [[f64; 3]; 3]) -> DVec3 {
    let (values, vectors) = symmetric_eigen(a);
    let i = (0..3).min_by(|&i, &j| values[i].total_cmp(&values[j])).unwrap_or(0);
    vectors[i]
}

/// The eigenvalues of a symmetric 3 × 3 matrix in increasing order.
pub(crate) fn symmetric_eigenvalues(a: [[f64; 3]; 3]) -> [f64; 3] {
    let (mut values, _) = symmetric_eigen(a);
    values.sort_by(f64::total_cmp);
    values
}

/// Eigenvalues and unit eigenvectors of a symmetric 3 × 3 matrix (unordered), by cyclic Jacobi.
fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum();
    for _ in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        if off <= 1e-30 * scale || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // The rotation that zeroes a[p][q] (Numerical Recipes' stable form).
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = c * x - s * y;
                row[q] = s * x + c * y;
            }
            let (x, y) = (a[p], a[q]);
            a[p] = [0, 1, 2].map(|k| c * x[k] - s * y[k]);
            a[q] = [0, 1, 2].map(|k| s * x[k] + c * y[k]);
            for row in v.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = c * x - s * y;
                row[q] = s * x + c * y;
            }
        }
    }
    let vector = |i: usize| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize();
    ([a[0][0], a[1][1], a[2][2]], [vector(0), vector(1), vector(2)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_smallest_eigenvector_of_a_rotated_diagonal_is_its_rotated_axis() {
        // A rotated diag(3, 2, 0.5): the smallest eigenvector is the rotated z axis.
        let r = glam::DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let m = r * glam::DMat3::from_diagonal(DVec3::new(3.0, 2.0, 0.5)) * r.transpose();
        let a = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m.col(j)[i]));
        let e = smallest_eigenvector(a);
        assert!(e.dot(r * DVec3::Z).abs() > 1.0 - 1e-12, "{e}");
    }
}
