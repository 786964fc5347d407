//! A person's range from the camera, smoothed over time, for the floor found at the fit's start.
//!
//! The start places each body frame by frame by its apparent size alone (`fit::init`), and that
//! range errs from one frame to the next: on issue #14's hard scenes by 5.6 % (the median
//! person's standard deviation in log range, against the truth), temporally correlated and
//! heavy-tailed like the keypoint noise it comes from. A person's feet span only a metre or so of
//! depth at 5–8 m, so errors of 30–40 cm along the rays leave the floor's tilt loose (hard seed
//! 80's start floor was 25° off). But a body's range changes smoothly: people walk, run and turn,
//! they do not jump back and forth by 40 cm from one frame to the next. So the floor's start reads
//! each planted foot at the range of a robust local fit to the person's log range over the
//! frames around it, which brings the error to 2.4 % on those scenes (3.3 → 1.1 % on the default
//! generator's). Each body is scaled about the camera centre, so its image does not change.
//!
//! But smoothed is not always better: on the default generator's scenes a planted foot's range
//! errs less at its frame's own range than its body's does (its error is not all the body's), and
//! there the smoothed feet put the start's floor 1.3° off on average instead of 0.9° (on the hard
//! scenes 2.4° instead of 3.2°). [`start_floor`] can also read the feet both ways and take the
//! smoothed reading only where the two disagree: where the frames' own errors are large enough
//! to move the floor. Neither is the default yet (`OptimizeConfig::start_ranges`).

use glam::{DMat2, DMat3, DVec3};

use super::floor::{FeetFrom, Gauge, SizedPerson, Sizing, normal_of_people, size_with_normal};

/// Where the people's floor at the start reads each planted foot's range
/// (`OptimizeConfig::start_ranges`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartRanges {
    /// At its frame's own range, as the apparent size placed the body.
    AsPlaced,
    /// At its person's range smoothed over time.
    Smoothed,
    /// Both ways, the smoothed reading where the two floors' normals differ by more than
    /// [`READINGS_DISAGREE_DEG`].
    Either,
}

/// The two readings of the start's feet give normals further apart than this, degrees: the
/// frames' own range errors move the floor, and the smoothed reading is taken. Measured on the
/// start's floors (mean error against the truth; hard seeds 1–86 / the default generator's family
/// and crowd seeds 1–11 with depth, 90 frames): each foot at its frame's range 3.2° / 0.85°,
/// smoothed 2.4° / 1.25°; either, at 1°: 2.4° / 1.1°, at 2°: 2.5° / 0.85° (no default scene
/// switched), at 3°: 2.6° / 0.85°, at 4°: 2.6° / 0.85°, at 6°: 2.9° / 0.85°. Not 2°: on the
/// default family seed 2 over 60 frames the readings are 3.3° apart and the frames' own is the
/// right one (the camera 1.55 m above the floor against the true 1.60; smoothed, 1.80).
pub const READINGS_DISAGREE_DEG: f64 = 4.0;

/// The people's floor at the start and everyone's size on it (`fit::floor::size_from_floor`),
/// from the planted feet read at their frames' own ranges (`as_placed`) and at their people's
/// smoothed ones (`smoothed`; the same people, the same frames), as `choice` says. With
/// [`StartRanges::Either`] the frames' own reading decides whether there is a floor at all (as it
/// always did), and the smoothed one replaces it where their normals disagree. Also returns the
/// reading taken.
pub fn start_floor(
    as_placed: &[SizedPerson],
    smoothed: &[SizedPerson],
    gauge: Gauge,
    choice: StartRanges,
) -> Option<(Sizing, StartRanges)> {
    let own = || normal_of_people(as_placed, FeetFrom::ApparentSize);
    let smooth = || normal_of_people(smoothed, FeetFrom::SmoothedApparentSize);
    let (reading, n) = match choice {
        StartRanges::AsPlaced => (StartRanges::AsPlaced, own()?),
        StartRanges::Smoothed => (StartRanges::Smoothed, smooth()?),
        StartRanges::Either => {
            let own = own()?;
            match smooth() {
                Some(s) if s.angle_between(own).to_degrees() > READINGS_DISAGREE_DEG => {
                    (StartRanges::Smoothed, s)
                }
                _ => (StartRanges::AsPlaced, own),
            }
        }
    };
    let people = if reading == StartRanges::Smoothed { smoothed } else { as_placed };
    size_with_normal(people, n, gauge).map(|sizing| (sizing, reading))
}

/// Half the window of the local fit, seconds: a step takes about half a second, so the window
/// holds a stride and the fit follows a walker's turn.
pub const RANGE_WINDOW_S: f64 = 0.5;
/// Reweighting passes of the robust fit (Huber), after the first plain one.
const ROBUST_PASSES: usize = 2;
/// Huber's threshold in robust standard deviations of the window's residuals.
const HUBER_K: f64 = 1.5;

/// Per frame of one person, the factor that takes the body from its own range to the smoothed one
/// (multiply the body's points by it, about the camera centre). `frames` are the video frames of
/// `translations` (increasing); `fps` turns them into seconds. A frame with fewer than two others
/// in its window, or a degenerate translation, keeps its range (factor 1).
pub fn smoothed_range_factors(frames: &[usize], translations: &[DVec3], fps: f64) -> Vec<f64> {
    let log_range: Vec<Option<f64>> = translations
        .iter()
        .map(|t| Some(t.length()).filter(|r| r.is_finite() && *r > 1e-6).map(f64::ln))
        .collect();
    let half = RANGE_WINDOW_S * fps.max(1e-6);
    (0..frames.len())
        .map(|i| {
            let Some(own) = log_range[i] else { return 1.0 };
            let window: Vec<(f64, f64)> = (0..frames.len())
                .filter_map(|j| {
                    let dt = frames[j] as f64 - frames[i] as f64;
                    (dt.abs() <= half).then_some((dt, log_range[j]?))
                })
                .collect();
            local_fit_at_zero(&window, half).map_or(1.0, |smooth| (smooth - own).exp())
        })
        .collect()
}

/// The value at Δt = 0 of a robust weighted least-squares polynomial (quadratic where the window
/// holds five points or more, else a line) through (Δt, y), tricube-weighted out to `half`.
fn local_fit_at_zero(points: &[(f64, f64)], half: f64) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let degree = if points.len() >= 5 { 2 } else { 1 };
    let tricube = |dt: f64| (1.0 - (dt.abs() / (half + 1.0)).powi(3)).powi(3);
    let mut weights: Vec<f64> = points.iter().map(|&(dt, _)| tricube(dt)).collect();
    let mut value = None;
    for pass in 0..=ROBUST_PASSES {
        let coefficients = weighted_polynomial(points, &weights, degree)?;
        let at = |dt: f64| coefficients.iter().rev().fold(0.0, |acc, c| acc * dt + c);
        value = Some(coefficients[0]);
        if pass == ROBUST_PASSES {
            break;
        }
        let residuals: Vec<f64> = points.iter().map(|&(dt, y)| y - at(dt)).collect();
        let mut absolute: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
        absolute.sort_by(f64::total_cmp);
        let scale = 1.4826 * absolute[absolute.len() / 2] + 1e-9;
        for ((w, r), &(dt, _)) in weights.iter_mut().zip(&residuals).zip(points) {
            *w = tricube(dt) * (HUBER_K * scale / r.abs().max(1e-300)).min(1.0);
        }
    }
    value
}

/// Coefficients c₀ + c₁·x (+ c₂·x²) of the weighted least-squares fit (its normal equations);
/// `None` when singular.
fn weighted_polynomial(points: &[(f64, f64)], weights: &[f64], degree: usize) -> Option<Vec<f64>> {
    let (mut normal, mut rhs) = (DMat3::ZERO, DVec3::ZERO);
    for (&(x, y), &w) in points.iter().zip(weights) {
        let powers = DVec3::new(1.0, x, x * x);
        normal += DMat3::from_cols(powers * powers.x, powers * powers.y, powers * powers.z) * w;
        rhs += powers * (w * y);
    }
    let solution = if degree >= 2 {
        (normal.determinant().abs() > 1e-12).then(|| normal.inverse() * rhs)?.to_array().to_vec()
    } else {
        let line = DMat2::from_cols(normal.x_axis.truncate(), normal.y_axis.truncate());
        (line.determinant().abs() > 1e-12).then(|| line.inverse() * rhs.truncate())?.to_array().to_vec()
    };
    solution.iter().all(|v| v.is_finite()).then_some(solution)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A walker coming nearer along a curve, whose per-frame range the start got wrong by a few
    /// per cent (and once by a third): the factors bring every frame back near the true range.
    #[test]
    fn a_walkers_noisy_ranges_come_back_to_the_smooth_path() {
        let frames: Vec<usize> = (0..60).collect();
        let truth: Vec<DVec3> = frames
            .iter()
            .map(|&t| {
                let s = t as f64 / 30.0;
                DVec3::new(-1.0 + 0.9 * s, 0.8, 7.0 - 1.1 * s + 0.2 * s * s)
            })
            .collect();
        // A deterministic ±4 % zig-zag and one burst frame 35 % too far.
        let noisy: Vec<DVec3> = truth
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let error = if i == 31 { 1.35 } else { 1.0 + 0.04 * [1.0, -0.6, -1.0, 0.7][i % 4] };
                *t * error
            })
            .collect();
        let factors = smoothed_range_factors(&frames, &noisy, 30.0);
        let error = |points: &[DVec3]| -> f64 {
            let logs: Vec<f64> =
                points.iter().zip(&truth).map(|(p, t)| (p.length() / t.length()).ln().abs()).collect();
            logs.iter().sum::<f64>() / logs.len() as f64
        };
        let smoothed: Vec<DVec3> = noisy.iter().zip(&factors).map(|(p, k)| *p * *k).collect();
        let (before, after) = (error(&noisy), error(&smoothed));
        assert!(before > 0.03, "the noise is there: {before}");
        assert!(after < 0.01, "mean |log range error| {before:.4} -> {after:.4}");
        assert!(
            (smoothed[31].length() / truth[31].length()).ln().abs() < 0.02,
            "the burst frame is brought back"
        );
    }

    /// A body that truly moves smoothly keeps its range, however it moves within a window
    /// (a quadratic path is followed exactly), and lonely frames keep theirs.
    #[test]
    fn a_smooth_path_and_lonely_frames_keep_their_ranges() {
        let frames: Vec<usize> = (0..40).chain([200, 260]).collect();
        let path: Vec<DVec3> = frames
            .iter()
            .map(|&t| {
                let s = t as f64 / 30.0;
                DVec3::new(0.5 * s, 1.0, 4.0 + 1.5 * s - 0.9 * s * s)
            })
            .collect();
        let factors = smoothed_range_factors(&frames, &path, 30.0);
        for (i, k) in factors.iter().enumerate().take(40) {
            assert!((k - 1.0).abs() < 2e-3, "frame {i}: factor {k}");
        }
        assert_eq!(&factors[40..], &[1.0, 1.0]);
        let degenerate = smoothed_range_factors(&[0, 1, 2], &[DVec3::ZERO, DVec3::Z, DVec3::NAN], 30.0);
        assert!(degenerate.iter().all(|k| k.is_finite()));
    }
}
