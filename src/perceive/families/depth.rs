//! Depth maps → normalised disparity on the working grid (1 = nearest).
//!
//! Inverse-depth models (Depth-Anything, MiDaS, DPT) give relative disparity already; metric
//! models give depth, turned into disparity as 1/depth. Either way the map is resampled to the
//! grid through the letterbox/crop record and normalised per frame (min-max, or percentiles).

use ndarray::Array2;

use super::super::manifest::DepthNormalise;
use super::super::model::Outputs;
use super::super::preprocess::Affine;
use super::{Grid, bilinear};
use crate::perceive::PerceiveError;

/// Metric depths below this (metres) are treated as this, so 1/depth stays finite.
const MIN_DEPTH_M: f32 = 1e-3;

pub fn decode_depth(
    outputs: &Outputs,
    metric: bool,
    normalise: DepthNormalise,
    tensor: (u32, u32),
    to_video: &Affine,
    grid: &Grid,
) -> Result<Array2<f32>, PerceiveError> {
    let (_, t) = outputs.get("depth")?;
    let (h, w) = match t.shape[..] {
        [h, w] | [1, h, w] | [1, 1, h, w] | [1, h, w, 1] => (h, w),
        _ => {
            return Err(outputs
                .error("depth", format!("has shape {:?}; expected [1, h, w] or [1, 1, h, w]", t.shape)));
        }
    };
    if h == 0 || w == 0 {
        return Err(outputs.error("depth", "is empty"));
    }
    let map: Vec<f32> =
        if metric { t.data.iter().map(|&d| 1.0 / d.max(MIN_DEPTH_M)).collect() } else { t.data.clone() };
    // Output cells may be coarser than the input tensor (a stride-2 head, say).
    let (kx, ky) = (w as f64 / f64::from(tensor.0), h as f64 / f64::from(tensor.1));
    let mut grid_values = Array2::<f32>::zeros((grid.rows, grid.cols));
    for ((v, u), value) in grid_values.indexed_iter_mut() {
        let (x, y) = grid.centre(u, v);
        let (tx, ty) = to_video.to_tensor(x, y);
        *value = bilinear(&map, w, h, tx * kx, ty * ky);
    }
    normalise_disparity(&mut grid_values, normalise);
    Ok(grid_values)
}

/// Maps the frame's disparity into [0, 1] in place. A constant map becomes all zeros.
pub fn normalise_disparity(values: &mut Array2<f32>, normalise: DepthNormalise) {
    let (low, high) = match normalise {
        DepthNormalise::MinMax => {
            values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
        }
        DepthNormalise::Percentile { low, high } => {
            let mut sorted: Vec<f32> = values.iter().copied().collect();
            sorted.sort_by(f32::total_cmp);
            (percentile(&sorted, low), percentile(&sorted, high))
        }
    };
    let range = high - low;
    values.mapv_inplace(|v| if range > 0.0 { ((v - low) / range).clamp(0.0, 1.0) } else { 0.0 });
}

/// Linear interpolation between order statistics (numpy's default).
fn percentile(sorted: &[f32], p: f64) -> f32 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = p / 100.0 * (sorted.len() - 1) as f64;
    let (i, f) = (rank.floor() as usize, (rank - rank.floor()) as f32);
    let next = sorted[(i + 1).min(sorted.len() - 1)];
    sorted[i] * (1.0 - f) + next * f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_normalisation_clamps_outliers() {
        let mut v = Array2::from_shape_vec((1, 5), vec![0.0, 1.0, 2.0, 3.0, 100.0]).unwrap();
        normalise_disparity(&mut v, DepthNormalise::Percentile { low: 0.0, high: 75.0 });
        assert_eq!(v.as_slice().unwrap(), &[0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0]);
        let mut m = Array2::from_shape_vec((1, 3), vec![2.0, 4.0, 3.0]).unwrap();
        normalise_disparity(&mut m, DepthNormalise::MinMax);
        assert_eq!(m.as_slice().unwrap(), &[0.0, 1.0, 0.5]);
    }
}
