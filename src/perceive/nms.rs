//! Boxes and greedy non-maximum suppression.

/// `[x0, y0, x1, y1]`.
pub type Bbox = [f64; 4];

pub fn area(b: &Bbox) -> f64 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

pub fn iou(a: &Bbox, b: &Bbox) -> f64 {
    let inter = area(&[a[0].max(b[0]), a[1].max(b[1]), a[2].min(b[2]), a[3].min(b[3])]);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Indices of the kept candidates, best score first: each kept box suppresses every lower-scored
/// one overlapping it by more than `iou_threshold`. NaN scores sort last and are never kept.
pub fn nms(boxes: &[Bbox], scores: &[f32], iou_threshold: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..boxes.len()).filter(|&i| !scores[i].is_nan()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        if kept.iter().all(|&k| iou(&boxes[k], &boxes[i]) <= iou_threshold) {
            kept.push(i);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suppresses_overlaps_keeps_the_best() {
        let boxes = [[0.0, 0.0, 10.0, 10.0], [1.0, 1.0, 11.0, 11.0], [20.0, 0.0, 30.0, 10.0]];
        assert!((iou(&boxes[0], &boxes[1]) - 81.0 / 119.0).abs() < 1e-12);
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.3], 0.5), vec![1, 2]);
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.3], 0.7), vec![1, 0, 2]);
    }
}
