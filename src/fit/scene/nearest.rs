//! Nearest-point queries over the scene cloud through its k-d tree (kiddo's immutable tree), with
//! a brute-force search standing in when the tree could not be built.

use std::num::NonZero;

use glam::DVec3;
use kiddo::SquaredEuclidean;

use super::cloud::SceneCloud;

impl SceneCloud {
    /// The point nearest to `p` and its Euclidean distance from `p`, metres; `None` for an empty
    /// cloud.
    pub fn nearest(&self, p: DVec3) -> Option<(DVec3, f64)> {
        let i = *self.nearest_indices(p, 1).first()?;
        let q = self.points[i];
        Some((q, q.distance(p)))
    }

    /// The mean p̄ of the `k` points nearest to `p` (all of them when the cloud has fewer) and
    /// the distance ‖p − p̄‖ from `p` to that **mean**, metres; `None` for an empty cloud or
    /// k = 0. The contact term pulls a body's lowest vertex to p̄ and gates on this distance
    /// (ζ = 20 cm), so the gate measures the same gap the pull closes: over a floor p̄ lies on
    /// the floor below `p` and the distance is the height above it.
    pub fn nearest_mean(&self, p: DVec3, k: usize) -> Option<(DVec3, f64)> {
        let indices = self.nearest_indices(p, k);
        if indices.is_empty() {
            return None;
        }
        let mean = indices.iter().map(|&i| self.points[i]).sum::<DVec3>() / indices.len() as f64;
        Some((mean, mean.distance(p)))
    }

    /// Indices of the `k` nearest points, nearest first.
    fn nearest_indices(&self, p: DVec3, k: usize) -> Vec<usize> {
        let Some(k) = NonZero::new(k.min(self.points.len())) else {
            return Vec::new();
        };
        match &self.tree {
            Some(tree) => tree
                .query(&p.to_array())
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect(),
            None => brute_force_nearest(&self.points, p, k.get()),
        }
    }
}

/// The `k` points nearest to `p` by sorting all of them.
fn brute_force_nearest(points: &[DVec3], p: DVec3, k: usize) -> Vec<usize> {
    let mut order: Vec<(f64, usize)> =
        points.iter().enumerate().map(|(i, q)| (q.distance_squared(p), i)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    order.into_iter().take(k).map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::scene::SceneConfig;
    use crate::fit::scene::floor_plane::SplitMix;
    use crate::fit::scene::test_room::{synthetic, uniform};

    #[test]
    fn nearest_queries_match_brute_force() {
        let s = synthetic();
        let cloud = SceneCloud::build(&s.obs, &s.ranges, &s.k, &SceneConfig::default()).unwrap();
        let mut rng = SplitMix(7);
        let mut r = |lo: f64, hi: f64| lo + (hi - lo) * uniform(rng.next());
        for _ in 0..200 {
            let p = DVec3::new(r(-4.0, 4.0), r(-2.0, 2.0), r(1.0, 10.0));
            let brute = brute_force_nearest(&cloud.points, p, cloud.len());
            let (q, d) = cloud.nearest(p).unwrap();
            assert!(
                (d - cloud.points[brute[0]].distance(p)).abs() < 1e-12 && (q.distance(p) - d).abs() < 1e-12
            );
            for k in [1, 32, cloud.len() + 5] {
                let n = k.min(cloud.len());
                let mean = brute[..n].iter().map(|&i| cloud.points[i]).sum::<DVec3>() / n as f64;
                let (m, d) = cloud.nearest_mean(p, k).unwrap();
                assert!((m - mean).length() < 1e-9, "k {k}: {m} vs {mean}");
                assert!((d - mean.distance(p)).abs() < 1e-9);
            }
        }
        assert!(cloud.nearest_mean(DVec3::ZERO, 0).is_none());
    }
}
