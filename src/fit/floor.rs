//! The floor from the people (DESIGN §3.3): for caches without depth, and with depth unless the
//! scene cloud's is asked for (`optimize::FloorFrom`).
//!
//! A static camera watching people walk sees the floor through their planted feet. Each person's
//! size is one number the 2D evidence leaves free — scaling a body by k about the camera centre
//! (s ← k·s, Γ ← k·Γ) leaves every projection unchanged — and the floor fixes it: the planted feet
//! of one person over many frames must lie on the one plane that everybody's feet lie on. So the
//! floor and the sizes are found together:
//!
//! 1. the floor's normal: the direction in which no person's feet spread ([`normal_from_walkers`]:
//!    linear, whatever the sizes are at the start), then refined where the feet's errors are —
//!    along the camera's rays ([`refine_by_ranges`]);
//! 2. each person's k: their feet on the plane, k = −d / n·f (the median over their planted feet);
//! 3. the gauge d (everyone, and the plane, × one factor: the same picture): the stature prior —
//!    each adult in view a woman or a man, the scene at the size that makes the adults' heights
//!    likeliest ([`stature_gauge`]) — or the camera height the user gave.
//!
//! Who is an adult for the prior is decided from the heights the floor gives ([`adults`]): the
//! scene's people are a mixture of adults (log-normal about [`ADULT_STATURE_M`]) and children
//! (anywhere from an infant to a teenager), and the adults are the k tallest for the k under
//! which, scaled so that those k average the prior, everyone's heights are likeliest. So a child's
//! height comes from the floor, never from the prior, and a 10-year-old beside a short adult is
//! not counted as a short adult. The fit then keeps the feet on this plane (`energy::floor`),
//! refits it every few iterations from the bodies as they move, and holds the gauge with
//! `energy::stature`. With depth those refits keep the tilt; it is looked at once more, from the
//! bodies energy I has fitted, before the floor first holds them ([`second_look_normal`]).

use glam::DVec3;

use super::scene::Plane;
use crate::video::Intrinsics;

/// The mean stature of the adults in view, metres: a world-wide adult mean of both sexes
/// (NCD-RisC 2016: about 1.63 m for women, 1.76 m for men, born 1996); the documented gauge of a
/// scene without depth or a known camera height.
pub const ADULT_STATURE_M: f64 = 1.70;
/// The spread of adult statures in log height: women and men pooled (NCD-RisC 2016: means 1.63
/// and 1.76 m, each with a standard deviation of about 7 cm), about 0.056 in ln metres.
pub const ADULT_STATURE_LOG_SD: f64 = 0.056;
/// Children's statures, metres: anywhere from a one-year-old to a teenager not yet at adult
/// height, equally likely in log height (the mixture's child part says only "some child").
pub const CHILD_STATURE_RANGE_M: (f64, f64) = (0.7, 1.65);
/// The share of adults among the people in view that the mixture expects (children are the
/// minority in most footage; the choice matters only where the heights leave it open).
pub const ADULT_SHARE: f64 = 0.7;
/// A foot is planted when it moves less than this many body heights per second in the image: a
/// walker's swing foot moves at about two body heights per second, the body at about one.
pub const PLANTED_HEIGHTS_PER_S: f64 = 0.35;
/// ... or, for a person in whom that finds no planted frame at all, less than this fraction of
/// the hips' speed. A runner's stance foot rolls from heel to toe: its ankle moves at 0.1–0.9
/// heights per second in the image while the hips move at 2–4 and the swing foot at 4–6 (the
/// truth of hard seed 32's runner), so the walker's limit found no planted frame in a run, and a
/// runner crossing the view gave the floor nothing (seed 32: the floor 10.6° off, a 6-year-old
/// 18 % small). Only as the fallback: a runner's stance feet, at the apparent size that places
/// them at the fit's start, err more from frame to frame than a walker's, and where the walker's
/// limit already found some (hard seed 19's runner) the extra ones turned the start's floor 7.2°
/// off instead of 2.2°.
pub const PLANTED_BODY_FRACTION: f64 = 0.3;
/// The floor is flat enough when its least spread is below this fraction of the next one
/// (variances): feet of walkers on a floor give a thin, wide cloud. At the people's apparent
/// sizes each foot's range errs by a few per cent from frame to frame, along rays that dip
/// steeply under a camera tilted well down, which thickens the cloud (the rays' refinement,
/// [`refine_by_ranges`], then takes those errors out): on issue #14's hard scenes 5 of 24 clips
/// of walkers came out 0.13–0.20 thick and were refused at the 0.1 this was, leaving their fits
/// without a floor.
pub const MAX_FLATNESS: f64 = 0.25;
/// Feet that trace one line (with the image's verticals to settle the tilt about it) must be
/// thinner than this fraction of the walk (variances).
pub const MAX_LINE_FLATNESS: f64 = 0.02;
/// The floor's normal is at most this far from the camera's up, degrees.
pub const MAX_TILT_DEG: f64 = 70.0;
/// With depth, a clip shorter than this, seconds, takes the scene cloud's floor instead of the
/// people's: a second of walking gives each person a step or two, too few to hold the floor
/// (family seed 2 at 30 frames: the camera 1.09 m above it against the true 1.60, MRPE 269 mm
/// against the cloud's 116; at 60 frames 1.50 m; a 20-frame scene sized its 6-year-old 15 %
/// small). Without depth there is nothing else to stand on.
pub const MIN_CLIP_S_WITH_DEPTH: f64 = 1.5;
/// Fewer planted feet than this: no floor.
pub const MIN_FEET: usize = 12;
/// The people's centred feet must spread at least this much across the floor (the second
/// standard deviation, metres), else its tilt is not determined.
pub const MIN_SPREAD_M: f64 = 0.2;
/// How much the people's upright 2D axes count in the floor's normal refitted from fitted bodies
/// ([`FeetFrom::FittedBodies`]), as a spread of feet (m²): as much as feet spread 20 cm across.
/// Feet that spread far more decide the normal; where they do not (everyone walks nearly along one
/// line, the depth noise not far below the sideways spread), the image's verticals settle the tilt
/// about that line.
pub const UPRIGHT_PRIOR_M2: f64 = 0.04;
/// The same for the start's feet at smoothed ranges ([`FeetFrom::SmoothedApparentSize`]), and the factor on
/// [`UPRIGHT_RANGE_WEIGHT`] there: a tenth. These weights were chosen when the start read each foot
/// at its frame's own range, whose errors spread the feet across their walk and so kept the axes
/// mostly out; read at the person's smoothed range (`fit::range_smoothing`) the feet spread only
/// as far as they truly do, the axes were called on fully, and they are weak evidence: they
/// converge slowly at these fields of view and lean with the walk (on hard seed 80 they turned the
/// start's floor 17° off where the feet alone put it within 2°). Measured on the start's floors
/// of hard seeds 1–86 (mean error against the truth): 3.2° with each foot at its own range;
/// smoothed, 3.2° with the axes at full weight, 2.4° at a tenth, 2.2° at a twentieth, 2.2° at a
/// fiftieth; on the default generator's family and crowd seeds 1–11 (90 frames, with depth) 0.9°
/// at the frames' own ranges, smoothed 1.2° with the axes at full weight and 1.3° at a tenth.
pub const START_UPRIGHT_FACTOR: f64 = 0.1;
/// How much the upright 2D axes count against the feet once the normal is refined by ranges
/// ([`refine_by_ranges`]), where the feet leave the tilt about their walk open: the axes' mean
/// squared sine (axis plane against the normal) weighs this much against the feet's mean squared
/// log-range residual. The axes lean with the walk and the perspective (alone they put the tilt
/// 2–6° off on our scenes), so they count only as much as the feet need them: fully where the
/// feet spread less than [`MIN_SPREAD_M`] across their walk (the second standard deviation), not
/// at all beyond [`AXES_UNNEEDED_SPREAD_M`], linearly in the variance between. Chosen on family
/// seeds 1 and 3 and crowd seeds 1, 2 and 6 (family 3, everyone along one line: 0.21 m; the
/// others 0.32–0.41 m, where any weight of the axes tilted the floor further off).
pub const UPRIGHT_RANGE_WEIGHT: f64 = 0.3;
/// Feet spread this far across their walk (m, second standard deviation) settle the floor's tilt
/// about it without the image's verticals.
pub const AXES_UNNEEDED_SPREAD_M: f64 = 0.3;
/// Gauss-Newton steps of the range refinement (it converges in three or four).
const RANGE_STEPS: usize = 8;
/// A 2D body axis (mid-ankles to mid-shoulders) shorter than this, pixels, says little about its
/// direction.
const MIN_AXIS_PX: f64 = 10.0;

const COCO_LEFT_SHOULDER: usize = 5;
const COCO_RIGHT_SHOULDER: usize = 6;
const COCO_LEFT_HIP: usize = 11;
const COCO_RIGHT_HIP: usize = 12;
const COCO_LEFT_ANKLE: usize = 15;
const COCO_RIGHT_ANKLE: usize = 16;

/// Per frame of one person: whether one of their feet is planted, from the 2D ankles' speed
/// (body heights per second, the height being the keypoints' vertical extent) against
/// [`PLANTED_HEIGHTS_PER_S`] or, for a person that limit finds never planted (a runner), a
/// fraction of the hips' speed ([`PLANTED_BODY_FRACTION`]). Frames without confident ankles on
/// both sides of a neighbour are not planted.
pub fn planted_frames(
    keypoints: &[[[f32; 3]; 17]],
    frames: &[usize],
    fps: f64,
    min_confidence: f32,
) -> Vec<bool> {
    let extent = |kp: &[[f32; 3]; 17]| {
        let ys: Vec<f32> = kp.iter().filter(|k| k[2] >= min_confidence).map(|k| k[1]).collect();
        let lo = ys.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = ys.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        (ys.len() >= 4).then(|| f64::from(hi - lo)).filter(|h| *h > 1.0)
    };
    let speed = |a: usize, b: usize, joint: usize| -> Option<f64> {
        let (p, q) = (keypoints[a][joint], keypoints[b][joint]);
        if p[2] < min_confidence || q[2] < min_confidence {
            return None;
        }
        let height = extent(&keypoints[a])?;
        let dt = (frames[b] as f64 - frames[a] as f64).abs() / fps;
        (dt > 0.0).then(|| f64::from((p[0] - q[0]).hypot(p[1] - q[1])) / height / dt)
    };
    let hips = |a: usize, b: usize| -> Option<f64> {
        let (l, r) = (speed(a, b, COCO_LEFT_HIP)?, speed(a, b, COCO_RIGHT_HIP)?);
        Some((l + r) / 2.0)
    };
    let planted_under = |limit: &dyn Fn(f64) -> f64| -> Vec<bool> {
        (0..frames.len())
            .map(|i| {
                let neighbours = [i.checked_sub(1), Some(i + 1).filter(|&j| j < frames.len())];
                [COCO_LEFT_ANKLE, COCO_RIGHT_ANKLE].iter().any(|&joint| {
                    let speeds: Vec<(f64, f64)> = neighbours
                        .iter()
                        .flatten()
                        .filter(|&&j| frames[j].abs_diff(frames[i]) <= 2)
                        .filter_map(|&j| {
                            let body = hips(i, j).unwrap_or(0.0);
                            speed(i, j, joint).map(|s| (s, body))
                        })
                        .collect();
                    !speeds.is_empty() && speeds.iter().all(|&(s, body)| s < limit(body))
                })
            })
            .collect()
    };
    let walking = planted_under(&|_| PLANTED_HEIGHTS_PER_S);
    if walking.iter().any(|&p| p) {
        return walking;
    }
    planted_under(&|body| PLANTED_HEIGHTS_PER_S.max(PLANTED_BODY_FRACTION * body))
}

/// Where the planted feet handed to [`normal_from_walkers`] come from, which says where their
/// errors lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeetFrom {
    /// Bodies placed by their apparent size (the fit's start): each foot's direction is sure, its
    /// range errs from frame to frame, so the normal is refined by ranges ([`refine_by_ranges`]).
    ApparentSize,
    /// The same, each foot read at its person's range smoothed over time
    /// (`fit::range_smoothing`): refined by ranges too, the image's verticals at
    /// [`START_UPRIGHT_FACTOR`] of their weight.
    SmoothedApparentSize,
    /// Bodies the fit has already moved onto a floor (the refits): the range errors are gone
    /// into the fit's compromise with the 2D evidence, and the pooled spread is used as it is.
    /// (Refined by ranges there, the refits drifted: 11.8° at the start to 13.6° over 250
    /// iterations on crowd seed 1, truth 12°.)
    FittedBodies,
}

/// The floor's upward normal from the planted feet of several people, each at an unknown size,
/// and the planes that hold their upright 2D axes (see [`axis_planes`]).
///
/// Scaling a person about the camera centre moves their feet onto a plane parallel to the floor:
/// so whatever their sizes, every person's feet (minus their own mean) lie in planes with the
/// floor's normal, which is the direction of least spread of all people's centred feet pooled —
/// a linear solve, no alternation. People stand upright, so the normal also lies in every plane
/// through the camera centre that holds a standing person's 2D axis: those enter as a prior worth
/// [`UPRIGHT_PRIOR_M2`] of spread (the normal is the smallest eigenvector of S + w·mean(m·mᵀ)
/// over the planes' normals m), which settles the tilt about a line that everyone walked along.
/// It is the image's own evidence (the verticals converge on the vertical vanishing point), so it
/// does not lean on a lifted body's orientation. Feet further than three robust deviations from
/// their person's plane (a misdetected ankle, a jump) are left out and the normal solved again.
/// For feet of bodies at their apparent size ([`FeetFrom::ApparentSize`]) that solve is the start
/// of [`refine_by_ranges`], which takes their errors where they are: along the rays.
/// `None` when the feet cannot determine it: too few, nobody walked, or the pooled spread is not
/// clearly flat (a plane, or with the axes a thin line: not a cloud of noisy feet).
pub fn normal_from_walkers(feet: &[Vec<DVec3>], axes: &[DVec3], from: FeetFrom) -> Option<DVec3> {
    let upright_factor = match from {
        FeetFrom::SmoothedApparentSize => START_UPRIGHT_FACTOR,
        FeetFrom::ApparentSize | FeetFrom::FittedBodies => 1.0,
    };
    let upright = (axes.len() >= MIN_FEET).then(|| {
        let mut p = [[0.0; 3]; 3];
        for m in axes {
            let m = m.to_array();
            for (i, row) in p.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += upright_factor * UPRIGHT_PRIOR_M2 * m[i] * m[j] / axes.len() as f64;
                }
            }
        }
        p
    });
    let mut kept: Vec<Vec<DVec3>> = feet.iter().filter(|f| f.len() >= 3).cloned().collect();
    let mut normal = None;
    for _ in 0..3 {
        let count: usize = kept.iter().map(Vec::len).sum();
        if count < MIN_FEET {
            return None;
        }
        let mut scatter = pooled_spread(&kept);
        let values = super::scene::symmetric_eigenvalues(scatter);
        log::debug!(
            "floor from {count} planted feet of {} people: spread variances {values:?} m²",
            kept.len()
        );
        // Increasing: the floor is flat when its thickness is small against the spread.
        let walked = values[2].max(0.0).sqrt() >= MIN_SPREAD_M;
        let spans_plane =
            values[1].max(0.0).sqrt() >= MIN_SPREAD_M && values[0].max(0.0) <= MAX_FLATNESS * values[1];
        // Along one line the feet fix only the slope along it: the axes settle the rest, as
        // long as the feet are thin against the walk (not a cloud of noise).
        let thin_line = upright.is_some() && values[0].max(0.0) <= MAX_LINE_FLATNESS * values[2];
        if !walked || !(spans_plane || thin_line) {
            return None;
        }
        if let Some(p) = upright {
            for (row, prior) in scatter.iter_mut().zip(p) {
                for (v, w) in row.iter_mut().zip(prior) {
                    *v += w;
                }
            }
        }
        let mut n = super::scene::smallest_eigenvector(scatter);
        if n.dot(DVec3::NEG_Y) < 0.0 {
            n = -n;
        }
        let n = match from {
            FeetFrom::ApparentSize | FeetFrom::SmoothedApparentSize => {
                let (full, none) = (MIN_SPREAD_M.powi(2), AXES_UNNEEDED_SPREAD_M.powi(2));
                let need = ((none - values[1]) / (none - full)).clamp(0.0, 1.0);
                refine_by_ranges(&kept, axes, upright_factor * UPRIGHT_RANGE_WEIGHT * need, n)
            }
            FeetFrom::FittedBodies => n,
        };
        normal = Some(n);
        // Robust deviation of the feet from their person's plane, then the outliers out.
        let residuals = |person: &[DVec3]| -> Vec<f64> {
            let mean = person.iter().map(|f| n.dot(*f)).sum::<f64>() / person.len() as f64;
            person.iter().map(|f| n.dot(*f) - mean).collect()
        };
        let mut all: Vec<f64> = kept.iter().flat_map(|p| residuals(p)).map(f64::abs).collect();
        all.sort_by(f64::total_cmp);
        let limit = 3.0 * 1.4826 * all[all.len() / 2] + 1e-9;
        kept = kept
            .iter()
            .map(|p| p.iter().zip(residuals(p)).filter(|(_, r)| r.abs() <= limit).map(|(f, _)| *f).collect())
            .filter(|p: &Vec<DVec3>| p.len() >= 3)
            .collect();
    }
    normal.filter(|n| n.dot(DVec3::NEG_Y) >= MAX_TILT_DEG.to_radians().cos())
}

/// The covariance of every person's feet about their own mean, pooled over everyone (m²).
fn pooled_spread(people: &[Vec<DVec3>]) -> [[f64; 3]; 3] {
    let count: usize = people.iter().map(Vec::len).sum();
    let mut scatter = [[0.0; 3]; 3];
    for person in people {
        let mean = person.iter().sum::<DVec3>() / person.len() as f64;
        for f in person {
            let d = (*f - mean).to_array();
            for (i, row) in scatter.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += d[i] * d[j] / count as f64;
                }
            }
        }
    }
    scatter
}

/// The floor's normal refined where the feet's errors are: along the camera's rays.
///
/// A foot's direction from the camera is as sure as its 2D ankle; its range comes from the body's
/// apparent size and errs by a few per cent from frame to frame. The spread of the feet pooled
/// ([`normal_from_walkers`]' start) counts those range errors as spread across the floor — along
/// a ray that dips below the horizon, so they tilt the plane (2–10° on our scenes at the fit's
/// start). Here each person's feet lie on the plane n·x + d = 0 at their own size k, i.e. a foot
/// seen along the unit ray u at range ρ satisfies ln ρ + ln(−n·u) = ln(k·d) for every foot of that
/// person: the normal that makes g = ln ρ + ln(−n·u) constant per person (least squares on g,
/// each person's mean taken out, plus `axes_weight` × the axes' mean squared sine) is
/// the one the range errors do not tilt. Gauss-Newton on the normal's two tangent directions from
/// `start`; `start` back if a step would put a foot above the horizon.
pub fn refine_by_ranges(feet: &[Vec<DVec3>], axes: &[DVec3], axes_weight: f64, start: DVec3) -> DVec3 {
    let count: usize = feet.iter().map(Vec::len).sum();
    if count == 0 {
        return start;
    }
    let mut n = start;
    for _ in 0..RANGE_STEPS {
        // Tangent directions of the unit normal.
        let e1 = n.any_orthonormal_vector();
        let e2 = n.cross(e1);
        // Normal equations of the 2 × 2 Gauss-Newton step.
        let (mut h, mut b) = ([[0.0; 2]; 2], [0.0; 2]);
        let mut add = |r: f64, j: [f64; 2], w: f64| {
            for a in 0..2 {
                b[a] += w * j[a] * r;
                for c in 0..2 {
                    h[a][c] += w * j[a] * j[c];
                }
            }
        };
        for person in feet {
            // g and dg/dn per foot; d ln(−n·u) = u·dn / (n·u).
            let mut rows = Vec::with_capacity(person.len());
            for f in person {
                let (range, u) = (f.length(), f.normalize_or_zero());
                let along = n.dot(u);
                if along >= -1e-9 {
                    return start;
                }
                let grad = u / along;
                rows.push(((range.ln() + (-along).ln()), [grad.dot(e1), grad.dot(e2)]));
            }
            let m = rows.len() as f64;
            let mean_g = rows.iter().map(|r| r.0).sum::<f64>() / m;
            let mean_j = [0, 1].map(|a| rows.iter().map(|r| r.1[a]).sum::<f64>() / m);
            for (g, j) in rows {
                add(g - mean_g, [j[0] - mean_j[0], j[1] - mean_j[1]], 1.0 / count as f64);
            }
        }
        if !axes.is_empty() && axes_weight > 0.0 {
            let w = axes_weight / axes.len() as f64;
            for m in axes {
                add(m.dot(n), [m.dot(e1), m.dot(e2)], w);
            }
        }
        let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
        if det.abs() < 1e-300 || !det.is_finite() {
            return n;
        }
        let step = [(h[1][1] * b[0] - h[0][1] * b[1]) / det, (h[0][0] * b[1] - h[1][0] * b[0]) / det];
        let next = (n - e1 * step[0] - e2 * step[1]).normalize();
        let moved = next.angle_between(n);
        n = next;
        if moved < 1e-9 {
            break;
        }
    }
    if !n.is_finite() { start } else { n }
}

/// Per planted frame of one person with confident ankles and shoulders: the unit normal of the
/// plane through the camera centre that holds their 2D body axis (mid-ankles to mid-shoulders,
/// `k` the camera). An upright person's gravity direction lies in that plane.
pub fn axis_planes(
    keypoints: &[[[f32; 3]; 17]],
    planted: &[bool],
    k: &Intrinsics,
    min_confidence: f32,
) -> Vec<DVec3> {
    let ray = |x: f64, y: f64| DVec3::new((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
    keypoints
        .iter()
        .zip(planted)
        .filter(|(_, planted)| **planted)
        .filter_map(|(kp, _)| {
            let joints = [COCO_LEFT_ANKLE, COCO_RIGHT_ANKLE, COCO_LEFT_SHOULDER, COCO_RIGHT_SHOULDER];
            if joints.iter().any(|&j| kp[j][2] < min_confidence) {
                return None;
            }
            let mid = |a: usize, b: usize| {
                (f64::from(kp[a][0] + kp[b][0]) / 2.0, f64::from(kp[a][1] + kp[b][1]) / 2.0)
            };
            let (feet, shoulders) =
                (mid(COCO_LEFT_ANKLE, COCO_RIGHT_ANKLE), mid(COCO_LEFT_SHOULDER, COCO_RIGHT_SHOULDER));
            if (feet.0 - shoulders.0).hypot(feet.1 - shoulders.1) < MIN_AXIS_PX {
                return None;
            }
            ray(feet.0, feet.1).cross(ray(shoulders.0, shoulders.1)).try_normalize()
        })
        .collect()
}

/// The plane with `normal` through feet of people already at their sizes: the offset is the
/// median of −n·f, so a few feet in the air do not lift it.
pub fn plane_with_normal(normal: DVec3, feet: &[DVec3]) -> Option<Plane> {
    let mut offsets: Vec<f64> = feet.iter().map(|f| -normal.dot(*f)).collect();
    if offsets.is_empty() {
        return None;
    }
    offsets.sort_by(f64::total_cmp);
    let offset = offsets[offsets.len() / 2];
    (offset > 0.0).then_some(Plane { normal, offset })
}

/// One person as the sizing sees them: their planted feet (camera frame, at the current size) and
/// their height at the current size.
pub struct SizedPerson {
    pub feet: Vec<DVec3>,
    pub height_m: f64,
    /// The planes that hold their upright 2D axes ([`axis_planes`]).
    pub axes: Vec<DVec3>,
}

/// Where the gauge of the scene's size comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gauge {
    /// The adults in view at their likeliest size under the stature prior ([`stature_gauge`]).
    Stature,
    /// The camera is this high above the floor, metres (the user knows it).
    CameraHeight(f64),
}

/// The floor and each person's size factor k (scale and translation × k keep the picture).
#[derive(Debug, Clone, PartialEq)]
pub struct Sizing {
    pub floor: Plane,
    pub factors: Vec<f64>,
    /// The camera height the stature prior implies, metres (equal to the floor's offset unless the
    /// gauge was the user's camera height).
    pub stature_camera_height_m: f64,
}

/// The floor and everyone's size from their planted feet at their current sizes (module docs):
/// the normal from [`normal_from_walkers`]; with the floor at distance d, person p's feet f are
/// on it at k_p = −d / median(n·f); d is the gauge. A person without planted feet keeps the
/// group's gauge factor (no evidence of their own). The fit's start reads the feet two ways
/// first (`fit::range_smoothing::start_floor`).
pub fn size_from_floor(people: &[SizedPerson], gauge: Gauge) -> Option<Sizing> {
    let normal = normal_of_people(people, FeetFrom::ApparentSize)?;
    size_with_normal(people, normal, gauge)
}

/// [`normal_from_walkers`] on everyone's planted feet and upright axes.
pub fn normal_of_people(people: &[SizedPerson], from: FeetFrom) -> Option<DVec3> {
    let feet: Vec<Vec<DVec3>> = people.iter().map(|p| p.feet.clone()).collect();
    let axes: Vec<DVec3> = people.iter().flat_map(|p| p.axes.iter().copied()).collect();
    normal_from_walkers(&feet, &axes, from)
}

/// Whether people's planted feet spread across their walk far enough ([`AXES_UNNEEDED_SPREAD_M`],
/// the pooled second standard deviation) to settle the floor's tilt by the rays alone, without
/// the image's verticals.
pub fn feet_settle_the_tilt(people: &[SizedPerson]) -> bool {
    let feet: Vec<Vec<DVec3>> = people.iter().map(|p| p.feet.clone()).filter(|f| f.len() >= 3).collect();
    if feet.is_empty() {
        return false;
    }
    let values = super::scene::symmetric_eigenvalues(pooled_spread(&feet));
    values[1] >= AXES_UNNEEDED_SPREAD_M.powi(2)
}

/// The floor's normal looked at again from bodies the fit has placed by the whole picture, before
/// the floor holds their feet ([`normal_from_walkers`] by the rays, without the image's verticals;
/// `OptimizeConfig::second_floor_look`).
///
/// At the start each body is placed frame by frame by its apparent size alone, and its range errs
/// by 4–8 % from one frame to the next (issue #14's hard scenes). Each person's feet span only a
/// few degrees of the camera's view below the horizon, so those errors leave the tilt loose: on
/// hard seeds 2, 4–10 and 17–32 the start's floor was 3.2° off on average, up to 10.6°. Energy I
/// then fits every person with one shape over the whole clip to all their keypoints, which takes
/// the ranges' errors down to 1–3 %, and the floor found again from the same feet is 2.0° off on
/// average (README "The people's floor looked at twice"). The verticals stay out: their planes
/// converge too weakly at these fields of view (alone they put the tilt up to 65° off on those
/// clips), and the fitted feet, less noisy, spread thinner across the walk, so
/// [`normal_from_walkers`]' rule would call on them more: on seed 43 that turned the floor 21°
/// off. Where the start's feet spread too little across the walk to do without the verticals
/// ([`feet_settle_the_tilt`]), the fit keeps the start's normal instead.
pub fn second_look_normal(people: &[SizedPerson]) -> Option<DVec3> {
    let feet: Vec<Vec<DVec3>> = people.iter().map(|p| p.feet.clone()).collect();
    normal_from_walkers(&feet, &[], FeetFrom::ApparentSize)
}

/// The floor with a given normal under people's planted feet at their current sizes, and each
/// person's size factor on it ([`size_from_floor`] past its normal).
pub fn size_with_normal(people: &[SizedPerson], normal: DVec3, gauge: Gauge) -> Option<Sizing> {
    // k_p for a floor at distance 1.
    let unit: Vec<Option<f64>> = people
        .iter()
        .map(|p| {
            let mut along: Vec<f64> = p.feet.iter().map(|f| normal.dot(*f)).collect();
            along.sort_by(f64::total_cmp);
            let a = *along.get(along.len() / 2)?;
            (a < -1e-6).then(|| -1.0 / a)
        })
        .collect();
    let heights: Vec<f64> = people.iter().zip(&unit).filter_map(|(p, k)| k.map(|k| p.height_m * k)).collect();
    let stature_height = stature_gauge(&heights)?;
    let offset = match gauge {
        Gauge::Stature => stature_height,
        Gauge::CameraHeight(h) => h,
    };
    // Without feet of their own a person keeps their size relative to the gauge.
    let fallback = offset / stature_height;
    let factors = unit.iter().map(|k| k.map_or(fallback, |k| k * offset)).collect();
    Some(Sizing { floor: Plane { normal, offset }, factors, stature_camera_height_m: stature_height })
}

/// Which of `heights_m` are adults for the stature prior (module docs): the k tallest, for the k
/// whose gauge — everyone × the factor that brings those k to [`ADULT_STATURE_M`] on average (log
/// heights) — makes everyone's heights likeliest under the adults-and-children mixture. The
/// heights' common scale is what the prior sets, so only their ratios decide: a toddler and a
/// 10-year-old beside two adults are children at the adults' gauge, and calling them adults would
/// make the adults giants. Non-finite heights are nobody.
pub fn adults(heights_m: &[f64]) -> Vec<bool> {
    let mut logs: Vec<f64> =
        heights_m.iter().filter(|h| h.is_finite() && **h > 0.0).map(|h| h.ln()).collect();
    if logs.is_empty() {
        return vec![false; heights_m.len()];
    }
    logs.sort_by(|a, b| b.total_cmp(a));
    let (mut best, mut best_k) = (f64::NEG_INFINITY, 1);
    let mut sum = 0.0;
    for k in 1..=logs.len() {
        sum += logs[k - 1];
        let shift = ADULT_STATURE_M.ln() - sum / k as f64;
        let likelihood: f64 = logs.iter().map(|l| mixture_log_density(l + shift)).sum();
        if likelihood > best {
            (best, best_k) = (likelihood, k);
        }
    }
    // The k-th tallest log height: everyone at least that tall is an adult (ties included).
    let shortest_adult = logs[best_k - 1];
    heights_m.iter().map(|h| h.is_finite() && *h > 0.0 && h.ln() >= shortest_adult).collect()
}

/// ln p(ln h) of one stature under the mixture: adults log-normal, children uniform in log height.
fn mixture_log_density(log_height: f64) -> f64 {
    let z = (log_height - ADULT_STATURE_M.ln()) / ADULT_STATURE_LOG_SD;
    let adult =
        ADULT_SHARE * (-0.5 * z * z).exp() / (ADULT_STATURE_LOG_SD * (2.0 * std::f64::consts::PI).sqrt());
    let (lo, hi) = (CHILD_STATURE_RANGE_M.0.ln(), CHILD_STATURE_RANGE_M.1.ln());
    let child = if (lo..=hi).contains(&log_height) { (1.0 - ADULT_SHARE) / (hi - lo) } else { 0.0 };
    (adult + child).max(f64::MIN_POSITIVE).ln()
}

/// Women's and men's mean statures, metres (NCD-RisC 2016, born 1996: 1.63 and 1.76 m; the
/// pooled mean [`ADULT_STATURE_M`] is their midpoint).
pub const ADULT_STATURES_BY_SEX_M: [f64; 2] = [1.63, 1.76];
/// The spread of one sex's statures in log height: about 7 cm at those means.
pub const ADULT_SEX_STATURE_LOG_SD: f64 = 0.042;

/// The factor that brings the adults among `heights_m` (chosen as for [`adult_mean_height`]) to
/// their likeliest common size, each adult a woman or a man, equally likely; `None` without
/// adults. A group's mean is not the pooled mean whatever its make-up: two women and a man
/// average about 1.67 m, and scaled to 1.70 the three come out 2 % tall.
pub fn stature_gauge(heights_m: &[f64]) -> Option<f64> {
    stature_gauge_log(heights_m).map(|(u, _)| u.exp())
}

/// [`stature_gauge`] as ln k, and how ln k moves with each person's log height (0 for those who
/// are not adults): where the log-likelihood L(u) = Σ_a ln p(ln h_a + u) peaks, L′ = 0, so
/// d u / d ln h_a = −L_a″ / Σ_b L_b″. For one sex alone that is −1/|A|: the mean's.
pub fn stature_gauge_log(heights_m: &[f64]) -> Option<(f64, Vec<f64>)> {
    let adult = adults(heights_m);
    let logs: Vec<f64> = heights_m.iter().zip(&adult).filter(|(_, a)| **a).map(|(h, _)| h.ln()).collect();
    if logs.is_empty() {
        return None;
    }
    let sd = ADULT_SEX_STATURE_LOG_SD;
    // ln p of one log height, and its first and second derivatives.
    let density = |l: f64| -> (f64, f64, f64) {
        let (mut p, mut dp, mut ddp) = (0.0, 0.0, 0.0);
        for m in ADULT_STATURES_BY_SEX_M {
            let z = (l - m.ln()) / sd;
            let w = (-0.5 * z * z).exp();
            p += w;
            dp += -w * z / sd;
            ddp += w * (z * z - 1.0) / (sd * sd);
        }
        let p = p.max(f64::MIN_POSITIVE);
        (p.ln(), dp / p, ddp / p - (dp / p).powi(2))
    };
    let log_likelihood = |u: f64| -> f64 { logs.iter().map(|l| density(l + u).0).sum() };
    // The likelihood can have two peaks (is the one adult a woman or a man?): a grid over the
    // moves the gauge allows first.
    let mean = logs.iter().sum::<f64>() / logs.len() as f64;
    let centre = ADULT_STATURE_M.ln() - mean;
    const STEP: f64 = 0.005;
    let best = (-100..=100)
        .map(|i| centre + f64::from(i) * STEP)
        .max_by(|a, b| log_likelihood(*a).total_cmp(&log_likelihood(*b)))?;
    // The peak is where the slope L′ crosses zero downwards, inside the best cell: bisection on
    // the slope (the value alone is too flat there to place it closer than about 1e-9).
    let slope = |u: f64| -> f64 { logs.iter().map(|l| density(l + u).1).sum() };
    let (mut lo, mut hi) = (best - STEP, best + STEP);
    for _ in 0..60 {
        let mid = (lo + hi) / 2.0;
        if slope(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let u = (lo + hi) / 2.0;
    let curvature: Vec<f64> = logs.iter().map(|l| density(l + u).2).collect();
    let total: f64 = curvature.iter().sum();
    let mut adults_seen = curvature.iter();
    let sensitivity = adult
        .iter()
        .map(|&a| match (a, total < 0.0) {
            (true, true) => -adults_seen.next().copied().unwrap_or(0.0) / total,
            (true, false) => {
                adults_seen.next();
                -1.0 / logs.len() as f64
            }
            (false, _) => 0.0,
        })
        .collect();
    Some((u, sensitivity))
}

/// The geometric mean height of the adults, metres.
pub fn adult_mean_height(heights_m: &[f64]) -> Option<f64> {
    let adult = adults(heights_m);
    let logs: Vec<f64> = heights_m.iter().zip(&adult).filter(|(_, a)| **a).map(|(h, _)| h.ln()).collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

/// The camera against the floor: its height above it (metres), its tilt below the horizon and
/// its roll (degrees, positive = the image turned clockwise).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CameraPose {
    pub height_m: f64,
    pub tilt_deg: f64,
    pub roll_deg: f64,
}

impl CameraPose {
    /// From the floor's upward normal n in the camera frame (x right, y down, z forward): the
    /// forward axis z dips below the horizon by asin(−n_z); the roll is the angle of n's image
    /// projection from straight up.
    pub fn from_floor(floor: &Plane) -> Self {
        let n = floor.normal;
        Self {
            height_m: floor.offset,
            tilt_deg: (-n.z).clamp(-1.0, 1.0).asin().to_degrees(),
            roll_deg: n.x.atan2(-n.y).to_degrees(),
        }
    }
}

impl std::fmt::Display for CameraPose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "camera {:.2} m above the floor, tilted {:.1}° down, rolled {:.1}°",
            self.height_m, self.tilt_deg, self.roll_deg
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera 2.5 m up, tilted 15° down: the floor's normal in the camera frame.
    fn floor() -> Plane {
        let tilt = 15f64.to_radians();
        Plane { normal: DVec3::new(0.0, -tilt.cos(), -tilt.sin()), offset: 2.5 }
    }

    /// Points on `plane` around (x, z) positions in front of the camera.
    fn on_plane(plane: &Plane, x: f64, z: f64) -> DVec3 {
        // Solve n·(x, y, z) + d = 0 for y.
        let n = plane.normal;
        DVec3::new(x, -(plane.offset + n.x * x + n.z * z) / n.y, z)
    }

    #[test]
    fn camera_pose_reads_height_tilt_and_roll() {
        let pose = CameraPose::from_floor(&floor());
        assert!((pose.height_m - 2.5).abs() < 1e-12);
        assert!((pose.tilt_deg - 15.0).abs() < 1e-9, "{pose:?}");
        assert!(pose.roll_deg.abs() < 1e-9);
    }

    #[test]
    fn sizes_and_floor_are_recovered_from_wrongly_sized_walkers() {
        let truth = floor();
        // Three walkers: two adults (1.80, 1.62 m) and a child (1.15 m), each seen at the model's
        // mean height of 1.586 m, so each is placed at the wrong distance by true/1.586.
        let heights = [1.80, 1.62, 1.15];
        let people: Vec<SizedPerson> = heights
            .iter()
            .enumerate()
            .map(|(n, &h)| {
                let k_wrong = 1.586 / h;
                // Each walks in their own direction: one straight walk fixes only the floor's
                // slope along it, two directions fix the plane.
                let heading = (40.0 + 70.0 * n as f64).to_radians();
                let feet = (0..20)
                    .map(|t| {
                        let step = 0.2 * t as f64;
                        let (x, z) =
                            (-1.0 + n as f64 + step * heading.cos(), 5.0 + n as f64 + step * heading.sin());
                        on_plane(&truth, x, z) * k_wrong
                    })
                    .collect();
                SizedPerson { feet, height_m: 1.586, axes: Vec::new() }
            })
            .collect();
        let sizing = size_from_floor(&people, Gauge::Stature).expect("a floor");
        let found: Vec<f64> = sizing.factors.iter().map(|k| 1.586 * k).collect();
        // The adults' size is the prior's likeliest for the true heights (a man and a woman
        // near their sexes' means: within 1 %); the ratios are the floor's.
        let gauge = stature_gauge(&heights).unwrap();
        assert!((gauge - 1.0).abs() < 0.01, "{gauge}");
        for (f, h) in found.iter().zip(heights) {
            let expected = h * gauge;
            assert!((f - expected).abs() / expected < 0.005, "{found:?}");
        }
        assert!(sizing.floor.normal.dot(truth.normal) > (0.5f64).to_radians().cos(), "{:?}", sizing.floor);
        // With the true camera height as the gauge, the true sizes come back.
        let sizing = size_from_floor(&people, Gauge::CameraHeight(2.5)).expect("a floor");
        for (k, h) in sizing.factors.iter().zip(heights) {
            assert!((1.586 * k - h).abs() / h < 0.005, "{:?}", sizing.factors);
        }
    }

    #[test]
    fn the_second_look_is_taken_only_where_the_feet_span_the_floor() {
        let truth = floor();
        let walker = |heading_deg: f64, offset: f64| {
            let heading = heading_deg.to_radians();
            let feet = (0..20)
                .map(|t| {
                    let step = 0.2 * t as f64;
                    on_plane(&truth, offset + step * heading.cos(), 5.0 + offset + step * heading.sin())
                })
                .collect();
            SizedPerson { feet, height_m: 1.7, axes: Vec::new() }
        };
        // Two walks at right angles spread the feet about 0.8 m (the second standard deviation)
        // across either; two walks along parallel lines, each person's feet about their own
        // mean, spread them not at all across: there the verticals must settle the tilt.
        let crossing = [walker(40.0, 0.0), walker(130.0, 1.0)];
        let side_by_side = [walker(40.0, 0.0), walker(40.0, 0.5)];
        assert!(feet_settle_the_tilt(&crossing));
        assert!(!feet_settle_the_tilt(&side_by_side));
        assert!(!feet_settle_the_tilt(&[]));
        // By the rays alone, exact feet give the true floor back.
        let found = second_look_normal(&crossing).expect("a floor");
        assert!(found.angle_between(truth.normal) < 1e-6, "{found}");
    }

    #[test]
    fn standing_still_gives_no_floor() {
        let truth = floor();
        // Three people standing still, and one walking a straight line: no tilt across the line.
        let still: Vec<Vec<DVec3>> = (0..3)
            .map(|n| {
                (0..30).map(|t| on_plane(&truth, n as f64, 5.0) + DVec3::splat(t as f64 * 1e-4)).collect()
            })
            .collect();
        assert!(normal_from_walkers(&still, &[], FeetFrom::ApparentSize).is_none());
        let upright: Vec<DVec3> =
            still.iter().flatten().map(|f| f.cross(*f + truth.normal).normalize()).collect();
        assert!(normal_from_walkers(&still, &upright, FeetFrom::ApparentSize).is_none(), "nobody walked");
        let line: Vec<DVec3> =
            (0..30).map(|t| on_plane(&truth, 0.1 * t as f64, 5.0 + 0.1 * t as f64)).collect();
        assert!(normal_from_walkers(std::slice::from_ref(&line), &[], FeetFrom::ApparentSize).is_none());
        assert!(normal_from_walkers(&[line[..5].to_vec()], &[], FeetFrom::ApparentSize).is_none());
    }

    #[test]
    fn upright_axes_settle_the_tilt_about_a_line_walked_by_everyone() {
        let truth = floor();
        // Two people walking nearly along parallel lines (a 35 cm sway sideways), their depth
        // erring with the sway: the feet alone tilt the plane about the lines. Their bodies lean
        // 5° forward along the walk.
        let heading = DVec3::new(0.6, 0.0, 0.8);
        let walk = (heading - truth.normal * truth.normal.dot(heading)).normalize();
        let side = truth.normal.cross(walk);
        let lean = (truth.normal * 5f64.to_radians().cos() + walk * 5f64.to_radians().sin()).normalize();
        let mut axes = Vec::new();
        let people: Vec<Vec<DVec3>> = (0..2)
            .map(|n| {
                (0..30)
                    .map(|t| {
                        let sway = 0.35 * ((t as f64) * 0.9 + n as f64).sin();
                        let foot = on_plane(&truth, n as f64, 5.0) + walk * (0.1 * t as f64) + side * sway;
                        // The plane through the camera holding the foot and the shoulders above it.
                        axes.push(foot.cross(foot + lean * 1.4).normalize());
                        // Depth errs with the sideways position (a lifted start often does).
                        let noise = 0.3 * sway + 0.02 * (((t * 7 + n * 3) % 5) as f64 - 2.0);
                        foot + DVec3::Z * noise
                    })
                    .collect()
            })
            .collect();
        let error = |n: Option<DVec3>| n.expect("a normal").angle_between(truth.normal).to_degrees();
        let (without, with) = (
            error(normal_from_walkers(&people, &[], FeetFrom::FittedBodies)),
            error(normal_from_walkers(&people, &axes, FeetFrom::FittedBodies)),
        );
        assert!(without > 2.0, "the feet alone: {without:.2}°");
        // The sway's variance (0.06 m²) is near the prior's weight (0.04 m²): the axes take away
        // about half of the feet's error (none of it would be left with the weight far above).
        assert!(with < 0.65 * without, "with the axes: {with:.2}° (the feet alone: {without:.2}°)");
        // Refined by ranges (the fit's start), the verticals still settle it: these feet spread
        // about 25 cm across their walk, so the axes count at about half their weight.
        let (without, with) = (
            error(normal_from_walkers(&people, &[], FeetFrom::ApparentSize)),
            error(normal_from_walkers(&people, &axes, FeetFrom::ApparentSize)),
        );
        assert!(
            with < 0.65 * without,
            "by ranges, with the axes: {with:.2}° (the feet alone: {without:.2}°)"
        );
    }

    #[test]
    fn range_errors_along_the_rays_do_not_tilt_the_floor() {
        let truth = floor();
        // Three walkers at their own wrong sizes, each foot's range off by up to ±6 % (the body's
        // apparent size from frame to frame; a fixed pseudo-random number per foot), its
        // direction exact.
        let jitter = |i: usize| ((i as f64 * 12.9898).sin() * 43_758.545).fract();
        let people: Vec<Vec<DVec3>> = (0..3)
            .map(|n| {
                let k = [0.9, 1.1, 1.25][n];
                let heading = (30.0 + 60.0 * n as f64).to_radians();
                (0..40)
                    .map(|t| {
                        let step = 0.15 * t as f64;
                        let (x, z) =
                            (-1.5 + n as f64 + step * heading.cos(), 4.0 + n as f64 + step * heading.sin());
                        on_plane(&truth, x, z) * k * (1.0 + 0.06 * jitter(40 * n + t))
                    })
                    .collect()
            })
            .collect();
        // The pooled spread alone: the range errors tilt it.
        let pooled = crate::fit::scene::smallest_eigenvector(pooled_spread(&people));
        let pooled_error = pooled.dot(truth.normal).abs().min(1.0).acos().to_degrees();
        let found = normal_from_walkers(&people, &[], FeetFrom::ApparentSize).expect("a floor");
        let error = found.angle_between(truth.normal).to_degrees();
        assert!(pooled_error > 0.5, "the pooled spread: {pooled_error:.2}°");
        assert!(error < 0.25, "refined by ranges: {error:.3}° (the pooled spread: {pooled_error:.2}°)");
        // Feet spread this wide need no verticals, and verticals that lean 6° (walkers lean into
        // their walk) do not tilt them.
        let lean = (truth.normal * 6f64.to_radians().cos() + DVec3::Z * 6f64.to_radians().sin()).normalize();
        let leaning: Vec<DVec3> =
            people.iter().flatten().map(|f| f.cross(*f + lean * 1.4).normalize()).collect();
        let with_lean = normal_from_walkers(&people, &leaning, FeetFrom::ApparentSize).expect("a floor");
        let moved = with_lean.angle_between(found).to_degrees();
        assert!(moved < 0.01, "the leaning axes moved the floor by {moved:.3}°");
        // Exact feet give the exact normal.
        let exact: Vec<Vec<DVec3>> = (0..3)
            .map(|n| {
                (0..20)
                    .map(|t| on_plane(&truth, n as f64 + 0.1 * t as f64, 4.0 + 0.2 * t as f64 * n as f64))
                    .collect()
            })
            .collect();
        let found =
            refine_by_ranges(&exact, &[], 0.0, (truth.normal + DVec3::new(0.05, 0.0, 0.05)).normalize());
        assert!(found.angle_between(truth.normal) < 1e-9, "{found:?}");
    }

    #[test]
    fn axis_planes_hold_the_gravity_of_an_upright_person() {
        let truth = floor();
        let k = Intrinsics { fx: 800.0, fy: 800.0, cx: 320.0, cy: 240.0 };
        let project = |p: DVec3| [(k.fx * p.x / p.z + k.cx) as f32, (k.fy * p.y / p.z + k.cy) as f32, 0.9];
        let mut kp = [[0.0f32, 0.0, 0.1]; 17];
        let foot = on_plane(&truth, 1.0, 6.0);
        let shoulder = foot + truth.normal * 1.4;
        for (joint, p) in [(15, foot), (16, foot), (5, shoulder), (6, shoulder)] {
            kp[joint] = project(p + DVec3::X * if joint % 2 == 0 { 0.15 } else { -0.15 });
        }
        let planes = axis_planes(&[kp, kp], &[true, false], &k, 0.5);
        assert_eq!(planes.len(), 1, "planted frames only");
        assert!(planes[0].dot(truth.normal).abs() < 1e-3, "{planes:?}");
        kp[5][2] = 0.2; // an unsure shoulder
        assert!(axis_planes(&[kp], &[true], &k, 0.5).is_empty());
    }

    #[test]
    fn adults_are_the_tall_ones() {
        assert_eq!(adults(&[1.8, 1.65, 1.1]), vec![true, true, false]);
        assert_eq!(adults(&[0.9, 1.75, 1.7, 1.2, 1.6]), vec![false, true, true, false, true]);
        assert_eq!(adults(&[1.2]), vec![true]);
        assert_eq!(adults(&[1.7, f64::NAN, 1.0]), vec![true, false, false]);
    }

    #[test]
    fn a_ten_year_old_beside_a_short_adult_is_a_child_at_any_gauge() {
        // Synthetic crowd seed 1: a man 1.87, a woman 1.55, a boy of 14 at 1.54, a child of 10 at
        // 1.41 and a toddler at 0.94 m; the old rule (85 % of the 75th percentile) counted the
        // 10-year-old as an adult and made everyone 7 % too tall.
        let crowd = [1.87, 1.55, 1.54, 1.41, 0.94];
        for k in [0.8, 1.0, 1.07, 1.3] {
            let seen: Vec<f64> = crowd.iter().map(|h| h * k).collect();
            assert_eq!(adults(&seen), vec![true, true, true, false, false], "× {k}");
        }
        // Adults as far apart as a tall man and a short woman stay adults together (a 1.52 m
        // woman beside a 1.95 m man is as likely a 13-year-old: the heights cannot tell).
        assert_eq!(adults(&[1.88, 1.58, 1.75, 1.63]), vec![true; 4]);
        assert_eq!(adults(&[1.87, 1.55, 1.72, 1.80, 1.62, 1.66]), vec![true; 6]);
        // One adult and one child of 1.15 m: not two short adults.
        assert_eq!(adults(&[1.75, 1.15]), vec![true, false]);
    }

    #[test]
    fn the_gauge_brings_each_adult_to_the_likeliest_sex_not_the_group_to_the_pooled_mean() {
        // Two women at 1.63 m and a man at 1.76 m, all seen 10 % too large. Scaled to average
        // 1.70 m they would be 1.7 % too tall; the two sexes' statures overlap (1.8 standard
        // deviations apart), so the likeliest size leans towards the majority's other sex, by
        // 0.8 % here.
        let seen = [1.63 * 1.1, 1.76 * 1.1, 1.63 * 1.1];
        let k = stature_gauge(&seen).unwrap();
        assert!((k * 1.1 - 1.0).abs() < 0.009, "{k}");
        let pooled = ADULT_STATURE_M / adult_mean_height(&seen).unwrap();
        assert!((pooled * 1.1 - 1.0).abs() > 0.016, "{pooled}");
        // A man and a woman at the sexes' means stay; a child beside them does not count.
        let k = stature_gauge(&[1.76, 1.63, 1.05]).unwrap();
        assert!((k - 1.0).abs() < 1e-6, "{k}");
        let (_, sensitivity) = stature_gauge_log(&[1.76, 1.63, 1.05]).unwrap();
        assert_eq!(sensitivity[2], 0.0);
        assert!((sensitivity[0] + sensitivity[1] + 1.0).abs() < 1e-9, "{sensitivity:?}");
        assert!(stature_gauge(&[]).is_none());
    }

    #[test]
    fn planted_feet_are_the_slow_ones() {
        // A 100 px tall person at 10 fps: the left ankle still, the right one moving 30 px/frame.
        let frames: Vec<usize> = (0..5).collect();
        let keypoints: Vec<[[f32; 3]; 17]> = frames
            .iter()
            .map(|&t| {
                let mut kp = [[0.0, 0.0, 0.9]; 17];
                for (j, k) in kp.iter_mut().enumerate() {
                    k[1] = j as f32 * 100.0 / 16.0;
                }
                kp[COCO_LEFT_ANKLE][0] = 50.0;
                kp[COCO_RIGHT_ANKLE][0] = 30.0 * t as f32;
                kp
            })
            .collect();
        assert!(planted_frames(&keypoints, &frames, 10.0, 0.5).iter().all(|&p| p));
        let mut moving = keypoints.clone();
        for (t, kp) in moving.iter_mut().enumerate() {
            kp[COCO_LEFT_ANKLE][0] = 30.0 * t as f32;
        }
        assert!(planted_frames(&moving, &frames, 10.0, 0.5).iter().all(|&p| !p));
    }

    #[test]
    fn a_runners_rolling_stance_foot_is_planted_and_a_walkers_drifting_foot_is_not() {
        // 100 px tall at 30 fps; one ankle rolls forward at 0.6 heights per second (2 px a frame).
        let person = |hips_px_per_frame: f32| -> Vec<[[f32; 3]; 17]> {
            (0..6)
                .map(|t| {
                    let mut kp = [[0.0, 0.0, 0.9]; 17];
                    for (j, k) in kp.iter_mut().enumerate() {
                        k[1] = j as f32 * 100.0 / 16.0;
                    }
                    kp[COCO_LEFT_HIP][0] = hips_px_per_frame * t as f32;
                    kp[COCO_RIGHT_HIP][0] = hips_px_per_frame * t as f32;
                    kp[COCO_LEFT_ANKLE][0] = 2.0 * t as f32;
                    kp[COCO_RIGHT_ANKLE][0] = 15.0 * t as f32;
                    kp
                })
                .collect()
        };
        let frames: Vec<usize> = (0..6).collect();
        // A runner's hips at 3 heights per second: the foot at a fifth of that is planted.
        assert!(planted_frames(&person(10.0), &frames, 30.0, 0.5).iter().all(|&p| p));
        // A walker's hips at 1 height per second: a foot drifting at 0.6 is not.
        assert!(planted_frames(&person(3.3), &frames, 30.0, 0.5).iter().all(|&p| !p));
        // A runner whose foot is still in frames 0–2 (as slow as a walker's stance): those alone.
        let mut stopping = person(10.0);
        for kp in &mut stopping[..3] {
            kp[COCO_LEFT_ANKLE][0] = 0.0;
        }
        let planted = planted_frames(&stopping, &frames, 30.0, 0.5);
        assert_eq!(planted, [true, true, false, false, false, false], "{planted:?}");
    }
}
