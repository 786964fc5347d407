//! Counter-based random numbers: value n of stream s depends on (s, n) only, so every frame and
//! person draws the same numbers whatever the thread schedule, and a seed reproduces a scene.
//!
//! A scene has one seed (`SynthConfig::seed`); every random number of it comes from a stream
//! derived from that seed, a [`Purpose`] and the frame / person it is for ([`Rng::stream`]).
//! The purposes are listed once, in [`Purpose`], so no two draw the same numbers; one stream per
//! purpose (rather than one sequence for the scene) keeps each noise model's numbers its own:
//! changing how many numbers the mask noise draws leaves the keypoint noise as it was.

use crate::body::synthetic::uniform;

/// What a stream of a scene is for (its value is the stream's first key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// A person's individual size (keys: person).
    PersonSize = 0xA11,
    /// The disparity's affine, gamma and pixel noise (keys: frame).
    Disparity = 1,
    /// Mask boundary noise and splits (keys: frame).
    Masks = 2,
    /// A person's 2D pose and regressor body: misses, keypoint noise, swaps (keys: frame, person).
    Detection = 3,
    /// A false 2D detection (keys: frame).
    FalsePose = 4,
    /// The order of a frame's poses, bodies and mask instances (keys: frame).
    Order = 5,
    /// Who is in a drawn scene, what they do and where (no keys).
    Cast = 6,
    /// A drawn camera: size (key 0), rig and lens (key 1).
    View = 7,
    /// A keypoint's slowly wandering error (keys: person, keypoint, knot).
    KeypointDrift = 8,
    /// A person's bursts of misses (keys: person, window).
    MissBurst = 9,
    /// The disparity's spatial error field (keys: frame knot).
    DepthField = 10,
}

/// A stream of random numbers for one purpose (one person's keypoint noise in one frame, say).
#[derive(Debug, Clone)]
pub struct Rng {
    stream: u64,
    counter: u64,
}

impl Rng {
    /// A stream named by a seed and any number of keys (frame, person, purpose).
    pub fn new(seed: u64, keys: &[u64]) -> Self {
        let mut stream = seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x6A09_E667_F3BC_C909;
        for &k in keys {
            stream = (stream ^ k.wrapping_add(0x9E37_79B9)).wrapping_mul(0x1000_0000_01B3).rotate_left(29);
        }
        Self { stream, counter: 0 }
    }

    /// The stream of one purpose of the scene seeded `seed`, for the frame / person in `keys`.
    pub fn stream(seed: u64, purpose: Purpose, keys: &[u64]) -> Self {
        let mut all = Vec::with_capacity(keys.len() + 1);
        all.push(purpose as u64);
        all.extend_from_slice(keys);
        Self::new(seed, &all)
    }

    /// A random order of `n` items (Fisher–Yates): `order[i]` is the item that goes to place i.
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = ((self.uniform() * (i + 1) as f64) as usize).min(i);
            order.swap(i, j);
        }
        order
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.counter += 1;
        uniform(self.stream, self.counter)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutations_are_reproducible_and_every_order_occurs() {
        let mut seen = std::collections::BTreeSet::new();
        for t in 0..200 {
            let order = Rng::stream(1, Purpose::Order, &[t]).permutation(3);
            assert_eq!(order, Rng::stream(1, Purpose::Order, &[t]).permutation(3));
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, [0, 1, 2]);
            seen.insert(order);
        }
        assert_eq!(seen.len(), 6, "{seen:?}");
        assert!(Rng::new(1, &[]).permutation(0).is_empty());
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..5).map(|_| 0.0).scan(Rng::new(7, &[3, 1]), |r, _| Some(r.uniform())).collect();
        let b: Vec<f64> = (0..5).map(|_| 0.0).scan(Rng::new(7, &[3, 1]), |r, _| Some(r.uniform())).collect();
        let c: Vec<f64> = (0..5).map(|_| 0.0).scan(Rng::new(7, &[1, 3]), |r, _| Some(r.uniform())).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut r = Rng::new(1, &[]);
        let n = 20_000;
        let samples: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
    }
}
