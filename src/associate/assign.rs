//! One-to-one assignment by the Hungarian method (pathfinding's `kuhn_munkres`) with gating: a
//! maximum-weight partial matching where weights ≤ 0 mean "may not be paired".

use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;

/// Weights are scaled to integers with this resolution (kuhn_munkres needs an exact `Ord` type;
/// floats can make it loop). Weights are expected in about [0, 1]; 10⁶ keeps 6 digits.
const WEIGHT_SCALE: f64 = 1e6;

/// For each row, the column it is paired with, maximising the total weight over allowed pairs.
/// `weights[r][c] ≤ 0` (or not finite) forbids the pair (r, c). All rows must have the same
/// length.
pub(crate) fn assign(weights: &[Vec<f64>]) -> Vec<Option<usize>> {
    let rows = weights.len();
    let columns = weights.first().map_or(0, Vec::len);
    if rows == 0 || columns == 0 {
        return vec![None; rows];
    }
    let to_int = |w: f64| if w.is_finite() && w > 0.0 { (w * WEIGHT_SCALE).round() as i64 } else { 0 };
    // kuhn_munkres assigns every row, so the shorter side must be the rows. A forbidden pair
    // weighs 0, so taking it never beats leaving the two unpaired: it is dropped afterwards.
    let mut pairs = vec![None; rows];
    if rows <= columns {
        let matrix = Matrix::from_fn(rows, columns, |(r, c)| to_int(weights[r][c]));
        let (_, columns_of_rows) = kuhn_munkres(&matrix);
        for (r, c) in columns_of_rows.into_iter().enumerate() {
            if matrix[(r, c)] > 0 {
                pairs[r] = Some(c);
            }
        }
    } else {
        let matrix = Matrix::from_fn(columns, rows, |(c, r)| to_int(weights[r][c]));
        let (_, rows_of_columns) = kuhn_munkres(&matrix);
        for (c, r) in rows_of_columns.into_iter().enumerate() {
            if matrix[(c, r)] > 0 {
                pairs[r] = Some(c);
            }
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::assign;

    #[test]
    fn picks_the_best_total_not_the_greedy_pairs() {
        // Greedy would pair row 0 with column 0 (0.9) and leave row 1 with 0.1.
        let w = vec![vec![0.9, 0.8], vec![0.85, 0.1]];
        assert_eq!(assign(&w), vec![Some(1), Some(0)]);
    }

    #[test]
    fn forbidden_pairs_stay_unpaired_in_both_orientations() {
        let tall = vec![vec![0.5], vec![0.0], vec![0.7]];
        assert_eq!(assign(&tall), vec![None, None, Some(0)]);
        let wide = vec![vec![0.0, -1.0, f64::NAN]];
        assert_eq!(assign(&wide), vec![None]);
        assert_eq!(assign(&[]), Vec::<Option<usize>>::new());
        assert_eq!(assign(&[vec![], vec![]]), vec![None, None]);
    }
}
