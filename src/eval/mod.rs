//! Metrics of a capture against ground truth (a synthetic scene's `gt.json`), a first version of
//! the protocols in research/evaluation.md; the official MuPoTS/Panoptic protocols come later.
//!
//! People are matched to the truth by Hungarian assignment on their mean root distance over the
//! frames both have. Joint metrics use the 14 SMPL joints that stand for MuPoTS' PCK set (head,
//! neck, shoulders, elbows, wrists, hips, knees, ankles); the root is the pelvis. A ground-truth
//! person-frame counts when at least 4 keypoints are visible. All lengths are millimetres.

pub mod association;
pub mod bench;

use std::fmt;

use glam::DVec3;
use pathfinding::prelude::{Matrix, kuhn_munkres_min};
use serde::Serialize;

use crate::body::{BodyModel, BodyParams, Vertices, foot_vertices};
use crate::export::CaptureResult;
use crate::synth::Truth;

/// SMPL joints standing for MuPoTS' 14 PCK joints.
pub const PCK_JOINTS: [usize; 14] = [15, 12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7];
pub const PCK_THRESHOLD_MM: f64 = 150.0;
pub const ROOT_THRESHOLD_MM: f64 = 250.0;
/// A foot closer to the floor than this is in contact (the thresholds of GMD's foot-skating
/// measure, applied to the planted foot).
pub const CONTACT_HEIGHT_MM: f64 = 50.0;
/// A foot in contact that moves more than this between frames skates.
pub const SKATE_MM: f64 = 25.0;

#[derive(Debug, Clone, Serialize)]
pub struct PersonMetrics {
    pub truth_id: usize,
    pub preset: String,
    /// The matched predicted person, if any.
    pub predicted_id: Option<usize>,
    pub frames_evaluated: usize,
    pub mrpe_mm: f64,
    pub mpjpe_rel_mm: f64,
    pub height_true_m: f64,
    pub height_pred_m: f64,
    pub height_error_pct: f64,
    /// Median signed root error along the camera's ray to the true root (+: too far), and median
    /// root error across it. A monocular capture errs mostly along the ray; this says how much.
    pub root_along_ray_mm: f64,
    pub root_across_ray_mm: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Mean root position error.
    pub mrpe_mm: f64,
    /// Mean root-relative joint error.
    pub mpjpe_rel_mm: f64,
    pub pck_rel_150: f64,
    pub pck_abs_150: f64,
    /// The reference's matched rate: ground-truth roots with a prediction within 25 cm.
    pub root_recall_25: f64,
    /// Predictions within 25 cm of a ground-truth root.
    pub root_precision_25: f64,
    /// Score-ranked average precision of the predicted roots at 25 cm (3DMPPE's AP_root^25, see
    /// [`root_average_precision`]). Without `scores` in the result every prediction scores 1 and
    /// this is precision × recall at that single operating point.
    pub root_ap_25: f64,
    /// The reference's e_smooth: |‖g_t − g_{t−1}‖ − ‖p_t − p_{t−1}‖| averaged over joints and frames.
    pub e_smooth_mm: f64,
    /// Mean ‖Δ²p‖ of the predicted joints (mm per frame²).
    pub accel_mm: f64,
    /// Person-frames in which the planted (lower) foot, near the floor (< 5 cm), slides more than
    /// 2.5 cm along it, as a fraction of person-frames with a planted foot.
    pub foot_skating: f64,
    /// Mean depth of the lowest foot point below the floor, over person-frames.
    pub floor_penetration_mm: f64,
    /// Median distance of the lowest foot point from the true floor, over person-frames: how
    /// well the planted foot (for walkers and standers one foot is down) is on the floor.
    pub foot_floor_mm: f64,
    /// Ground-truth person-frames that have a matched prediction.
    pub coverage: f64,
    /// Predicted person-frames that match no visible true person (no root within 25 cm left to
    /// them in the frame-by-frame matching of `root_recall_25`): those the result says were
    /// observed, and those it flags as filled between sightings (`observed` false in result.json).
    pub phantom_observed: usize,
    pub phantom_filled: usize,
    /// Identity switches (CLEAR-MOT's IDSW): times a true person, matched in the frame-by-frame
    /// matching of `root_recall_25`, is matched to another predicted person than the last time.
    /// As in CLEAR-MOT, a true person keeps their last match while it stays within 25 cm.
    pub identity_switches: usize,
    /// The result's floor against the truth's, when it has one: the angle between their normals
    /// and the camera height above it (the plane's offset) relative to the truth's. A floor 1° off
    /// moves a person 8 m away about 14 cm up or down, and so, under a camera looking down at 20°,
    /// about 40 cm along their ray.
    pub floor_tilt_error_deg: Option<f64>,
    pub camera_height_error_pct: Option<f64>,
    pub people: Vec<PersonMetrics>,
}

/// Evaluates `result` against `truth`; `model` is the body model the result was made with (for
/// heights and feet).
pub fn evaluate(result: &CaptureResult, truth: &Truth, model: &BodyModel) -> Metrics {
    let gt_valid = |n: usize, t: usize| truth.people[n].visible_keypoints.get(t).is_some_and(|&v| v >= 4);
    let gt_joint = |n: usize, t: usize, j: usize| DVec3::from_array(truth.people[n].joints[t][j]) * 1000.0;
    let pred_frames: Vec<std::collections::HashMap<usize, usize>> =
        result.people.iter().map(|p| p.frames.iter().enumerate().map(|(i, &t)| (t, i)).collect()).collect();
    let pred_joint = |m: usize, i: usize, j: usize| DVec3::from_array(result.people[m].joints[i][j]) * 1000.0;

    // Match people on mean root distance over shared frames.
    let (n_gt, n_pred) = (truth.people.len(), result.people.len());
    let size = n_gt.max(n_pred).max(1);
    const FAR: i64 = 1_000_000_000;
    let mut costs = Matrix::new(size, size, FAR);
    for n in 0..n_gt {
        for m in 0..n_pred {
            let distances: Vec<f64> = (0..truth.frames.len())
                .filter(|&t| gt_valid(n, t))
                .filter_map(|t| {
                    pred_frames[m].get(&t).map(|&i| (pred_joint(m, i, 0) - gt_joint(n, t, 0)).length())
                })
                .collect();
            if !distances.is_empty() {
                costs[(n, m)] = (distances.iter().sum::<f64>() / distances.len() as f64).round() as i64;
            }
        }
    }
    let (_, assignment) = kuhn_munkres_min(&costs);
    let matched: Vec<Option<usize>> =
        (0..n_gt).map(|n| Some(assignment[n]).filter(|&m| m < n_pred && costs[(n, m)] < FAR)).collect();

    let mut root_errors = Vec::new();
    let mut rel_errors = Vec::new();
    let (mut pck_rel, mut pck_abs, mut pck_total) = (0usize, 0usize, 0usize);
    let (mut smooth_sum, mut smooth_count) = (0.0, 0usize);
    let mut gt_frames = 0usize;
    let mut people = Vec::new();
    for (n, &pred) in matched.iter().enumerate() {
        let valid_frames: Vec<usize> = (0..truth.frames.len()).filter(|&t| gt_valid(n, t)).collect();
        gt_frames += valid_frames.len();
        let (mut person_root, mut person_rel) = (Vec::new(), Vec::new());
        let (mut along_ray, mut across_ray) = (Vec::new(), Vec::new());
        let mut previous: Option<(usize, usize)> = None;
        for &t in &valid_frames {
            let Some(m) = pred else { break };
            let Some(&i) = pred_frames[m].get(&t) else {
                previous = None;
                continue;
            };
            let (g0, p0) = (gt_joint(n, t, 0), pred_joint(m, i, 0));
            person_root.push((p0 - g0).length());
            let ray = g0.normalize_or_zero();
            let along = (p0 - g0).dot(ray);
            along_ray.push(along);
            across_ray.push((p0 - g0 - ray * along).length());
            for &j in &PCK_JOINTS {
                let (g, p) = (gt_joint(n, t, j), pred_joint(m, i, j));
                let rel = ((p - p0) - (g - g0)).length();
                person_rel.push(rel);
                pck_total += 1;
                pck_rel += usize::from(rel < PCK_THRESHOLD_MM);
                pck_abs += usize::from((p - g).length() < PCK_THRESHOLD_MM);
            }
            if let Some((tp, ip)) = previous.filter(|(tp, _)| *tp + 1 == t) {
                for &j in &PCK_JOINTS {
                    let g = (gt_joint(n, t, j) - gt_joint(n, tp, j)).length();
                    let p = (pred_joint(m, i, j) - pred_joint(m, ip, j)).length();
                    smooth_sum += (g - p).abs();
                    smooth_count += 1;
                }
            }
            previous = Some((t, i));
        }
        let height_pred_m =
            pred.map_or(f64::NAN, |m| result.people[m].scale * model.height_m(&result.people[m].betas));
        let height_true_m = truth.people[n].height_m;
        people.push(PersonMetrics {
            truth_id: n,
            preset: truth.people[n].preset.clone(),
            predicted_id: pred.map(|m| result.people[m].id),
            frames_evaluated: person_root.len(),
            mrpe_mm: mean(&person_root),
            mpjpe_rel_mm: mean(&person_rel),
            height_true_m,
            height_pred_m,
            height_error_pct: 100.0 * (height_pred_m - height_true_m) / height_true_m,
            root_along_ray_mm: median(&mut along_ray),
            root_across_ray_mm: median(&mut across_ray),
        });
        root_errors.extend(person_root);
        rel_errors.extend(person_rel);
    }

    // Root detection at 25 cm, frame by frame: last matches kept while within it, then greedily
    // nearest first.
    let (mut tp, mut predictions) = (0usize, 0usize);
    let (mut phantom_observed, mut phantom_filled) = (0usize, 0usize);
    let mut last_match: Vec<Option<usize>> = vec![None; n_gt];
    let mut identity_switches = 0usize;
    for t in 0..truth.frames.len() {
        let gt_ids: Vec<usize> = (0..n_gt).filter(|&n| gt_valid(n, t)).collect();
        let gts: Vec<DVec3> = gt_ids.iter().map(|&n| gt_joint(n, t, 0)).collect();
        let pred_ids: Vec<usize> = (0..n_pred).filter(|&m| pred_frames[m].contains_key(&t)).collect();
        let (preds, observed): (Vec<DVec3>, Vec<bool>) = pred_ids
            .iter()
            .map(|&m| {
                let i = pred_frames[m][&t];
                (pred_joint(m, i, 0), result.people[m].observed.get(i).copied().unwrap_or(true))
            })
            .unzip();
        predictions += preds.len();
        let mut pairs: Vec<(f64, usize, usize)> = gts
            .iter()
            .enumerate()
            .flat_map(|(a, g)| preds.iter().enumerate().map(move |(b, p)| ((*p - *g).length(), a, b)))
            .collect();
        pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (mut used_gt, mut used_pred) = (vec![false; gts.len()], vec![false; preds.len()]);
        // CLEAR-MOT's rule: a true person keeps the predicted person they were last matched to
        // while it stays within the threshold, before anyone is matched afresh. So another
        // prediction passing nearer (two people crossing, one of them misplaced) does not count
        // as a switch and back.
        for (a, &n) in gt_ids.iter().enumerate() {
            let kept = last_match[n].and_then(|m| pred_ids.iter().position(|&id| id == m));
            if let Some(b) = kept
                && !used_pred[b]
                && (preds[b] - gts[a]).length() < ROOT_THRESHOLD_MM
            {
                used_gt[a] = true;
                used_pred[b] = true;
                tp += 1;
            }
        }
        for (d, a, b) in pairs {
            if d < ROOT_THRESHOLD_MM && !used_gt[a] && !used_pred[b] {
                used_gt[a] = true;
                used_pred[b] = true;
                tp += 1;
                let (n, m) = (gt_ids[a], pred_ids[b]);
                identity_switches += usize::from(last_match[n].is_some_and(|last| last != m));
                last_match[n] = Some(m);
            }
        }
        for (used, observed) in used_pred.iter().zip(&observed) {
            match (used, observed) {
                (false, true) => phantom_observed += 1,
                (false, false) => phantom_filled += 1,
                _ => {}
            }
        }
    }

    let truth_roots: Vec<Vec<DVec3>> = (0..truth.frames.len())
        .map(|t| (0..n_gt).filter(|&n| gt_valid(n, t)).map(|n| gt_joint(n, t, 0)).collect())
        .collect();
    let scored: Vec<ScoredRoot> = result
        .people
        .iter()
        .flat_map(|p| {
            p.frames.iter().enumerate().filter(|&(_, &t)| t < truth.frames.len()).map(|(i, &t)| ScoredRoot {
                frame: t,
                person: p.id,
                score: p.scores.get(i).copied().unwrap_or(1.0),
                root_mm: DVec3::from_array(p.joints[i][0]) * 1000.0,
            })
        })
        .collect();
    let root_ap_25 = root_average_precision(&truth_roots, &scored, ROOT_THRESHOLD_MM);

    let (accel_mm, foot_skating, floor_penetration_mm, foot_floor_mm) = motion_quality(result, truth, model);
    let true_normal = DVec3::from_array(truth.floor.normal);
    let floor_tilt_error_deg =
        result.floor.as_ref().map(|f| DVec3::from_array(f.normal).angle_between(true_normal).to_degrees());
    let camera_height_error_pct =
        result.floor.as_ref().map(|f| 100.0 * (f.offset - truth.floor.offset) / truth.floor.offset);
    Metrics {
        mrpe_mm: mean(&root_errors),
        mpjpe_rel_mm: mean(&rel_errors),
        pck_rel_150: ratio(pck_rel, pck_total),
        pck_abs_150: ratio(pck_abs, pck_total),
        root_recall_25: ratio(tp, gt_frames),
        root_precision_25: ratio(tp, predictions),
        root_ap_25,
        e_smooth_mm: if smooth_count == 0 { f64::NAN } else { smooth_sum / smooth_count as f64 },
        accel_mm,
        foot_skating,
        floor_penetration_mm,
        foot_floor_mm,
        coverage: ratio(root_errors.len(), gt_frames),
        phantom_observed,
        phantom_filled,
        identity_switches,
        floor_tilt_error_deg,
        camera_height_error_pct,
        people,
    }
}

/// A predicted root with its detection confidence, the input of [`root_average_precision`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredRoot {
    /// 0-based frame.
    pub frame: usize,
    /// The predicted person's id; breaks ties between equal scores.
    pub person: usize,
    /// Confidence, higher first.
    pub score: f64,
    /// Camera frame, millimetres.
    pub root_mm: DVec3,
}

/// Score-ranked average precision of root detections, the AP_root^25 of 3DMPPE
/// (research/evaluation.md §C.2) with two deliberate differences, both of detection AP as COCO
/// computes it:
///
/// 1. Predictions over all frames are ranked by score (highest first; equal scores by person id,
///    then frame). In that order each takes the nearest *untaken* ground-truth root of its frame
///    closer than `threshold_mm` and is a true positive, or else a false positive (a duplicate of a
///    person already taken, a root too far, a person not in the truth). 3DMPPE looks only at the
///    nearest root, taken or not, so there a prediction between two close people can be a false
///    positive although a free root lies within the threshold.
/// 2. Precision p_k and recall r_k are taken after each distinct score (a threshold cannot split
///    equal scores), recall over all valid ground-truth person-frames, and AP is the area under the
///    all-point interpolated curve (VOC 2010+, COCO): AP = Σ_k (r_k − r_{k−1})·max_{j≥k} p_j with
///    r_0 = 0. 3DMPPE sums the raw precision per prediction, Σ_n p_{n+1}·(r_{n+1} − r_n), which
///    leaves out the first prediction's step and makes tied scores depend on their order.
///
/// So with every score equal AP is precision × recall; missed people lower it through recall and
/// duplicates through precision, and it is 1 only when every ground-truth root is found and
/// every false positive scores below the lowest true positive.
///
/// `truth_mm`: [T] the valid ground-truth roots of each frame, camera frame, millimetres; a
/// prediction in a frame past the end is a false positive. NaN without ground truth, 0 without
/// predictions.
pub fn root_average_precision(truth_mm: &[Vec<DVec3>], predictions: &[ScoredRoot], threshold_mm: f64) -> f64 {
    let positives: usize = truth_mm.iter().map(Vec::len).sum();
    if positives == 0 {
        return f64::NAN;
    }
    let mut ranked: Vec<&ScoredRoot> = predictions.iter().collect();
    ranked.sort_by(|a, b| {
        b.score.total_cmp(&a.score).then(a.person.cmp(&b.person)).then(a.frame.cmp(&b.frame))
    });
    let mut taken: Vec<Vec<bool>> = truth_mm.iter().map(|g| vec![false; g.len()]).collect();
    // (recall, precision) after each distinct score.
    let mut curve: Vec<(f64, f64)> = Vec::new();
    let (mut tp, mut fp) = (0usize, 0usize);
    for (k, p) in ranked.iter().enumerate() {
        let nearest = truth_mm.get(p.frame).and_then(|gts| {
            gts.iter()
                .enumerate()
                .filter(|&(g, _)| !taken[p.frame][g])
                .map(|(g, root)| (g, (p.root_mm - *root).length()))
                .filter(|&(_, d)| d < threshold_mm)
                .min_by(|a, b| a.1.total_cmp(&b.1))
        });
        match nearest {
            Some((g, _)) => {
                taken[p.frame][g] = true;
                tp += 1;
            }
            None => fp += 1,
        }
        let last_of_score = ranked.get(k + 1).is_none_or(|next| next.score.total_cmp(&p.score).is_ne());
        if last_of_score {
            curve.push((tp as f64 / positives as f64, tp as f64 / (tp + fp) as f64));
        }
    }
    // Interpolate: the precision at a recall is the best precision at that recall or beyond.
    let mut best = 0.0f64;
    for point in curve.iter_mut().rev() {
        best = best.max(point.1);
        point.1 = best;
    }
    let mut previous_recall = 0.0;
    let mut ap = 0.0;
    for (recall, precision) in curve {
        ap += (recall - previous_recall) * precision;
        previous_recall = recall;
    }
    ap
}

/// Acceleration of the predicted joints, foot skating, floor penetration and the median foot
/// height (against the true floor plane).
fn motion_quality(result: &CaptureResult, truth: &Truth, model: &BodyModel) -> (f64, f64, f64, f64) {
    let (mut accel_sum, mut accel_count) = (0.0, 0usize);
    for p in &result.people {
        for i in 2..p.frames.len() {
            if p.frames[i] != p.frames[i - 2] + 2 {
                continue;
            }
            for &j in &PCK_JOINTS {
                let [a, b, c] = [i - 2, i - 1, i].map(|k| DVec3::from_array(p.joints[k][j]));
                accel_sum += (a - 2.0 * b + c).length() * 1000.0;
                accel_count += 1;
            }
        }
    }
    let Some(feet) = foot_vertices(model) else {
        return (accel_sum / accel_count.max(1) as f64, f64::NAN, f64::NAN, f64::NAN);
    };
    let normal = DVec3::from_array(truth.floor.normal);
    let offset = truth.floor.offset;
    let (mut contact, mut skating, mut penetration, mut person_frames) = (0usize, 0usize, 0.0, 0usize);
    let mut foot_heights = Vec::new();
    for p in &result.people {
        let mut previous: Option<(usize, Vec<DVec3>)> = None;
        for (i, &t) in p.frames.iter().enumerate() {
            let params = BodyParams {
                betas: &p.betas,
                pose: &p.pose[i],
                scale: p.scale,
                transl: DVec3::from_array(p.transl[i]),
            };
            let points = model.forward(&params, Vertices::Subset(&feet)).vertices;
            let lowest =
                points.iter().map(|x| (normal.dot(*x) + offset) * 1000.0).fold(f64::INFINITY, f64::min);
            penetration += (-lowest).max(0.0);
            foot_heights.push(lowest.abs());
            person_frames += 1;
            if let Some((_, prev)) = previous.as_ref().filter(|(tp, _)| tp + 1 == t) {
                // The planted foot is the lower one (its toe, small toe and heel points); while it
                // stays near the floor its centre should not slide along it.
                let low = |pts: &[DVec3], side: usize| {
                    pts[side * 3..side * 3 + 3]
                        .iter()
                        .map(|x| (normal.dot(*x) + offset) * 1000.0)
                        .fold(f64::INFINITY, f64::min)
                };
                let side = usize::from(low(prev, 1) < low(prev, 0));
                if low(&points, side) < CONTACT_HEIGHT_MM && low(prev, side) < CONTACT_HEIGHT_MM {
                    contact += 1;
                    let centre = |pts: &[DVec3]| pts[side * 3..side * 3 + 3].iter().sum::<DVec3>() / 3.0;
                    let step = centre(&points) - centre(prev);
                    let along_floor = (step - normal * normal.dot(step)).length() * 1000.0;
                    skating += usize::from(along_floor > SKATE_MM);
                }
            }
            previous = Some((t, points));
        }
    }
    (
        accel_sum / accel_count.max(1) as f64,
        ratio(skating, contact),
        penetration / person_frames.max(1) as f64,
        median(&mut foot_heights),
    )
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 { f64::NAN } else { a as f64 / b as f64 }
}

impl fmt::Display for Metrics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{:<22}{:>10.1}", "MRPE (mm)", self.mrpe_mm)?;
        writeln!(f, "{:<22}{:>10.1}", "MPJPE rel. (mm)", self.mpjpe_rel_mm)?;
        writeln!(f, "{:<22}{:>10.1}", "PCK rel. @150 (%)", 100.0 * self.pck_rel_150)?;
        writeln!(f, "{:<22}{:>10.1}", "PCK abs. @150 (%)", 100.0 * self.pck_abs_150)?;
        writeln!(f, "{:<22}{:>10.1}", "root recall @25 (%)", 100.0 * self.root_recall_25)?;
        writeln!(f, "{:<22}{:>10.1}", "root precision @25 (%)", 100.0 * self.root_precision_25)?;
        writeln!(f, "{:<22}{:>10.1}", "root AP @25 (%)", 100.0 * self.root_ap_25)?;
        writeln!(f, "{:<22}{:>10.2}", "e_smooth (mm)", self.e_smooth_mm)?;
        writeln!(f, "{:<22}{:>10.2}", "accel (mm/frame²)", self.accel_mm)?;
        writeln!(f, "{:<22}{:>10.1}", "foot skating (%)", 100.0 * self.foot_skating)?;
        writeln!(f, "{:<22}{:>10.1}", "floor penetration (mm)", self.floor_penetration_mm)?;
        writeln!(f, "{:<22}{:>10.1}", "foot above floor (mm)", self.foot_floor_mm)?;
        writeln!(f, "{:<22}{:>10.1}", "coverage (%)", 100.0 * self.coverage)?;
        writeln!(f, "{:<22}{:>10}", "phantom, observed", self.phantom_observed)?;
        writeln!(f, "{:<22}{:>10}", "phantom, filled", self.phantom_filled)?;
        writeln!(f, "{:<22}{:>10}", "identity switches", self.identity_switches)?;
        if let (Some(tilt), Some(height)) = (self.floor_tilt_error_deg, self.camera_height_error_pct) {
            writeln!(f, "{:<22}{:>10.1}", "floor tilt error (°)", tilt)?;
            writeln!(f, "{:<22}{:>+10.1}", "camera height err. (%)", height)?;
        }
        for p in &self.people {
            writeln!(
                f,
                "person {} ({}): MRPE {:.0} mm ({:+.0} along the ray, {:.0} across), MPJPE {:.0} mm, height {:.2} m vs {:.2} m ({:+.1} %), {} frames",
                p.truth_id,
                p.preset,
                p.mrpe_mm,
                p.root_along_ray_mm,
                p.root_across_ray_mm,
                p.mpjpe_rel_mm,
                p.height_pred_m,
                p.height_true_m,
                p.height_error_pct,
                p.frames_evaluated
            )?;
        }
        Ok(())
    }
}
