//! The people the 2D pose model missed.
//!
//! A bottom-up pose model (MoveNet) misses a pedestrian half hidden by a post, and gives one
//! pose for two people walking close together; a person detector (NanoDet) boxes most of them.
//! A `topdown-mask` model with `boxes = "pose2d+detector"` runs on the poses' boxes and then on
//! the detector's boxes that no pose accounts for, and poses those people from its own landmarks
//! (BlazePose's `ld_3d`) — in the same network run that gives their mask and their 3D start.
//!
//! Everyone is also followed from frame to frame, as MediaPipe's pose tracking does: the next
//! frame tries again the box of each person posed in this one — MoveNet's own pose box, or a
//! missed person's landmarks — when no pose there accounts for it. That bridges the frames where
//! MoveNet drops someone it posed the frame before, and lets the detector run on every n-th
//! frame only (`every` in its section). A person no pose and no detector box has confirmed for
//! [`MAX_UNCONFIRMED`] frames is no longer followed, so a box that drifts onto the background
//! does not live on.

use super::PersonBox;
use crate::observe::Pose2d;
use crate::perceive::nms::iou;

/// A detector box and a pose box overlapping by at least this are candidates for one person
/// (matched one to one, best overlap first).
const MATCH_IOU: f64 = 0.3;
/// A detector box left unmatched but overlapping some pose's box by this much is that person's
/// second box (a duplicate), not someone new.
const SAME_BOX_IOU: f64 = 0.6;
/// A landmark at or above this visibility takes part in the box a person is followed by.
const SEEN: f32 = 0.5;
/// Keypoints at or above this confidence in both poses take part in the same-person test
/// (MoveNet's association threshold: its confidences run lower than BlazePose's visibilities).
const COMPARED: f32 = 0.3;
/// Two poses whose boxes overlap this much, with tops and bottoms within [`SAME_EDGE`] of the
/// height, are one person.
const DUPLICATE_IOU: f64 = 0.5;
const SAME_EDGE: f64 = 0.15;
/// Two poses whose shared keypoints lie this close on average, as a fraction of the person's
/// height, are one person: the crop of a missed person's box locked onto a neighbour already posed.
const SAME_PERSON_DISTANCE: f64 = 0.12;
/// A candidate's pose (its landmarks' box, [`follow_box`]) must be centred inside the candidate's
/// box and be between 1/`FIT_HEIGHT` and `FIT_HEIGHT` times as tall. (Not an overlap test: a
/// 10 px wide far walker's box and landmarks a few pixels apart overlap little.)
const FIT_HEIGHT: f64 = 2.0;
/// Keypoints two poses must both see to be compared, and a pose must see to be followed.
const MIN_SHARED: usize = 4;
/// The followed box is the landmarks' extent grown by this fraction of its height on each side
/// (the landmarks stop at the ankles and the eyes).
const FOLLOW_MARGIN: f64 = 0.1;

/// A frame without a pose or detector box for a followed person counts against them; after this
/// many they are dropped (1 s at 10 frames/s).
const MAX_UNCONFIRMED: usize = 10;

/// A box to try a crop on, and how many frames running no pose or detector box has confirmed
/// the person in it (0: the detector's own box).
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub person: PersonBox,
    pub unconfirmed: usize,
}

/// The people of the last frame, followed into the next. One per segment model: frames reach it
/// in order.
#[derive(Debug, Default)]
pub struct MissedPeople {
    followed: Vec<Candidate>,
    /// Least height of a detector box worth a crop, as a fraction of min(W, H): the association's
    /// least pose extent for the 2D pose family (`min_pose_extent`), below which its pose would be
    /// dropped anyway (on the street clip: the traffic cones NanoDet boxes).
    pub min_extent: f64,
    /// Over the run: crops tried, and people posed from them.
    pub tried: usize,
    pub posed: usize,
}

impl MissedPeople {
    /// No one followed yet; detector boxes under `min_extent` of the short side are not tried.
    pub fn new(min_extent: f64) -> Self {
        Self { min_extent, ..Self::default() }
    }

    /// The boxes to try on this frame: where the detector ran (`detected` is its boxes), those no
    /// pose accounts for and at least `min_height` tall (smaller ones would give poses association
    /// drops: they are the street's traffic cones); then the people followed from the frame before that no pose and no
    /// box already tried accounts for. A followed person accounted for only by a neighbour's
    /// overlapping box stays a candidate: one whose pose is now the neighbour's is caught by its
    /// keypoints in [`verdicts`].
    pub fn candidates(
        &self,
        poses: &[Pose2d],
        detected: Option<&[PersonBox]>,
        min_height: f64,
    ) -> Vec<Candidate> {
        let pose_boxes: Vec<[f64; 4]> = poses.iter().map(|p| p.bbox.map(f64::from)).collect();
        let detected = detected.unwrap_or(&[]);
        let mut out: Vec<Candidate> = unaccounted(detected, &pose_boxes)
            .into_iter()
            .filter(|person| person.bbox[3] - person.bbox[1] >= min_height)
            .map(|person| Candidate { person, unconfirmed: 0 })
            .collect();
        for followed in &self.followed {
            let taken = pose_boxes
                .iter()
                .chain(out.iter().map(|c| &c.person.bbox))
                .any(|b| one_box(&followed.person.bbox, b));
            let confirmed = detected.iter().any(|d| iou(&followed.person.bbox, &d.bbox) >= MATCH_IOU);
            let unconfirmed = if confirmed { 0 } else { followed.unconfirmed + 1 };
            if !taken && unconfirmed <= MAX_UNCONFIRMED {
                out.push(Candidate { person: followed.person.clone(), unconfirmed });
            }
        }
        out
    }

    /// The people to look for in the next frame: this frame's poses by their boxes (confirmed by
    /// the pose model), and the admitted candidates by their landmarks' boxes.
    pub fn follow(&mut self, poses: &[Pose2d], admitted: Vec<Candidate>) {
        self.followed = poses
            .iter()
            .map(|p| Candidate {
                person: PersonBox { bbox: p.bbox.map(f64::from), score: p.score, pose_index: None },
                unconfirmed: 0,
            })
            .chain(admitted)
            .collect();
    }
}

/// What became of a candidate's crop (printed with `-vv`, counted in the summary).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// A new person, posed from the crop.
    Admitted,
    /// The network saw nobody in the crop (presence below the model's `min_score`).
    Absent,
    /// The pose found is not where the candidate's box is: a neighbour the crop locked onto, or
    /// a few landmarks collapsed on a sign ([`FIT_HEIGHT`]).
    Elsewhere,
    /// The pose found is a person already posed in this frame.
    Known,
}

/// After a run on the candidates: what each of them holds. A candidate is admitted when the
/// network saw a person in its crop (`present`), its pose (`decoded`) is where the candidate's box
/// is, and it is not one already in `poses`, nor one admitted before it.
pub fn verdicts(
    candidates: &[Candidate],
    decoded: &[Pose2d],
    present: &[bool],
    poses: &[Pose2d],
) -> Vec<Verdict> {
    let mut admitted: Vec<usize> = Vec::new();
    let mut out = Vec::with_capacity(decoded.len());
    for (i, pose) in decoded.iter().enumerate() {
        let fits = follow_box(pose).is_some_and(|b| fits_box(&b, &candidates[i].person.bbox));
        let mut known = poses.iter().chain(admitted.iter().map(|&k| &decoded[k]));
        let verdict = if !present[i] {
            Verdict::Absent
        } else if !fits {
            Verdict::Elsewhere
        } else if known.any(|other| same_person(pose, other)) {
            Verdict::Known
        } else {
            admitted.push(i);
            Verdict::Admitted
        };
        out.push(verdict);
    }
    out
}

/// Whether a pose's box `pose` is where the candidate's box `candidate` is (see [`FIT_HEIGHT`]).
fn fits_box(pose: &[f64; 4], candidate: &[f64; 4]) -> bool {
    let (cx, cy) = ((pose[0] + pose[2]) / 2.0, (pose[1] + pose[3]) / 2.0);
    let inside = (candidate[0]..=candidate[2]).contains(&cx) && (candidate[1]..=candidate[3]).contains(&cy);
    let ratio = (pose[3] - pose[1]) / (candidate[3] - candidate[1]).max(1e-9);
    inside && (1.0 / FIT_HEIGHT..=FIT_HEIGHT).contains(&ratio)
}

/// The `boxes` that no pose box accounts for: boxes and poses are matched one to one by overlap
/// (best first, at least [`MATCH_IOU`]); an unmatched box is kept unless it overlaps some pose's
/// box by [`SAME_BOX_IOU`]. So of two detector boxes on a pair MoveNet posed as one, the one
/// matching the pose's box is accounted for and the other is tried.
fn unaccounted(boxes: &[PersonBox], pose_boxes: &[[f64; 4]]) -> Vec<PersonBox> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (b, person) in boxes.iter().enumerate() {
        for (p, pose_box) in pose_boxes.iter().enumerate() {
            let overlap = iou(&person.bbox, pose_box);
            if overlap >= MATCH_IOU {
                pairs.push((overlap, b, p));
            }
        }
    }
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let (mut box_taken, mut pose_taken) = (vec![false; boxes.len()], vec![false; pose_boxes.len()]);
    for &(_, b, p) in &pairs {
        if !box_taken[b] && !pose_taken[p] {
            box_taken[b] = true;
            pose_taken[p] = true;
        }
    }
    boxes
        .iter()
        .enumerate()
        .filter(|&(b, person)| {
            !box_taken[b] && pose_boxes.iter().all(|pose_box| iou(&person.bbox, pose_box) < SAME_BOX_IOU)
        })
        .map(|(_, person)| PersonBox { pose_index: None, ..person.clone() })
        .collect()
}

/// Whether `a` and `b` are one person: their keypoints seen by both lie on average within
/// [`SAME_PERSON_DISTANCE`] of the person's height of each other, or their boxes are one box —
/// overlapping by [`DUPLICATE_IOU`] with top and bottom within [`SAME_EDGE`] of the height. (Box
/// overlap alone is not enough: a woman walking in front of a man overlaps his box by 0.64, but
/// her head is a third of his height lower. And keypoints alone are not: two models' keypoints on
/// a 30 px far walker differ by more than a tenth of his height.)
fn same_person(a: &Pose2d, b: &Pose2d) -> bool {
    let (ba, bb) = (a.bbox.map(f64::from), b.bbox.map(f64::from));
    let height = (ba[3] - ba[1]).max(bb[3] - bb[1]).max(1.0);
    let shared: Vec<f64> = a
        .keypoints
        .iter()
        .zip(&b.keypoints)
        .filter(|(p, q)| p[2] >= COMPARED && q[2] >= COMPARED)
        .map(|(p, q)| f64::from(p[0] - q[0]).hypot(f64::from(p[1] - q[1])))
        .collect();
    let close = shared.len() >= MIN_SHARED
        && shared.iter().sum::<f64>() / (shared.len() as f64) < SAME_PERSON_DISTANCE * height;
    one_box(&ba, &bb) || close
}

/// Whether two boxes are one person's: overlapping by [`DUPLICATE_IOU`], with tops and bottoms
/// within [`SAME_EDGE`] of the height of each other.
fn one_box(a: &[f64; 4], b: &[f64; 4]) -> bool {
    let height = (a[3] - a[1]).max(b[3] - b[1]).max(1.0);
    iou(a, b) >= DUPLICATE_IOU
        && (a[1] - b[1]).abs() < SAME_EDGE * height
        && (a[3] - b[3]).abs() < SAME_EDGE * height
}

/// The box a person is looked for in the next frame: the extent of their seen keypoints with a
/// margin; `None` when too few are seen to place them.
pub fn follow_box(pose: &Pose2d) -> Option<[f64; 4]> {
    let seen: Vec<&[f32; 3]> =
        pose.keypoints.iter().filter(|k| k[2] >= SEEN && k[0].is_finite() && k[1].is_finite()).collect();
    if seen.len() < MIN_SHARED {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in seen {
        let (x, y) = (f64::from(k[0]), f64::from(k[1]));
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    let margin = FOLLOW_MARGIN * (y1 - y0).max(x1 - x0).max(1.0);
    Some([x0 - margin, y0 - margin, x1 + margin, y1 + margin])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(bbox: [f64; 4]) -> PersonBox {
        PersonBox { bbox, score: 0.5, pose_index: None }
    }

    /// A standing figure's 17 keypoints in `bbox`, every one seen.
    fn figure(bbox: [f32; 4]) -> Pose2d {
        let [x0, y0, x1, y1] = bbox;
        let (w, h) = (x1 - x0, y1 - y0);
        let keypoints = (0..17)
            .map(|k| {
                let t = k as f32 / 16.0;
                [x0 + w * (0.3 + 0.4 * ((k % 2) as f32)), y0 + h * (0.05 + 0.9 * t), 0.9]
            })
            .collect();
        Pose2d::detected(keypoints, bbox, 0.5)
    }

    #[test]
    fn a_box_no_pose_matches_is_tried_and_a_posed_persons_box_is_not() {
        let posed = [[100.0, 100.0, 140.0, 200.0]];
        let boxes = [person([102.0, 98.0, 141.0, 203.0]), person([300.0, 100.0, 340.0, 200.0])];
        let tried = unaccounted(&boxes, &posed);
        assert_eq!(tried.len(), 1);
        assert_eq!(tried[0].bbox, boxes[1].bbox);
    }

    #[test]
    fn of_a_pair_posed_as_one_the_second_persons_box_is_tried() {
        // MoveNet's one box spans both; NanoDet boxes each.
        let posed = [[100.0, 100.0, 180.0, 200.0]];
        let boxes = [person([100.0, 100.0, 145.0, 200.0]), person([135.0, 102.0, 180.0, 200.0])];
        let tried = unaccounted(&boxes, &posed);
        assert_eq!(tried.len(), 1, "{tried:?}");
        assert_eq!(tried[0].bbox, boxes[1].bbox);
        // A duplicate box of a person already matched is not tried.
        let boxes = [person([100.0, 100.0, 180.0, 200.0]), person([104.0, 100.0, 180.0, 204.0])];
        assert!(unaccounted(&boxes, &posed).is_empty());
    }

    fn candidate(bbox: [f64; 4]) -> Candidate {
        Candidate { person: person(bbox), unconfirmed: 0 }
    }

    #[test]
    fn admitted_people_are_new_present_and_where_their_box_is() {
        let known = [figure([100.0, 100.0, 140.0, 200.0])];
        // Crops of: someone new; one locked onto the known person; a sign (nobody present); the
        // new person again; a box beside the known person whose crop locked onto them; a sign whose
        // landmarks collapsed on a point.
        let candidates = [
            candidate([300.0, 100.0, 340.0, 200.0]),
            candidate([95.0, 95.0, 150.0, 205.0]),
            candidate([500.0, 100.0, 540.0, 200.0]),
            candidate([302.0, 101.0, 341.0, 201.0]),
            candidate([130.0, 100.0, 170.0, 230.0]),
            candidate([600.0, 100.0, 640.0, 200.0]),
        ];
        let decoded = [
            figure([300.0, 100.0, 340.0, 200.0]),
            figure([101.0, 100.0, 141.0, 201.0]),
            figure([500.0, 100.0, 540.0, 200.0]),
            figure([301.0, 100.0, 341.0, 200.0]),
            figure([101.0, 101.0, 140.0, 200.0]),
            figure([618.0, 148.0, 622.0, 152.0]),
        ];
        use Verdict::*;
        assert_eq!(
            verdicts(&candidates, &decoded, &[true, true, false, true, true, true], &known),
            [Admitted, Known, Absent, Known, Elsewhere, Elsewhere]
        );
        // Even with nobody posed, the box beside the person is not admitted: its landmarks are
        // where the person is, not where the box is.
        assert_eq!(verdicts(&candidates[4..5], &decoded[4..5], &[true], &[]), [Elsewhere]);
        // A pose whose keypoints are the known person's is theirs, whatever its box.
        let mut wide = figure([101.0, 100.0, 141.0, 201.0]);
        wide.bbox = [60.0, 100.0, 141.0, 201.0];
        assert!(same_person(&wide, &known[0]));
        // One person in front of another: their boxes overlap much, but the one in front stands
        // lower in the picture (her head a third of his height below his).
        let mut in_front = figure([100.0, 130.0, 140.0, 201.0]);
        in_front.keypoints.iter_mut().for_each(|k| k[0] += 6.0);
        assert!(iou(&in_front.bbox.map(f64::from), &known[0].bbox.map(f64::from)) > 0.6);
        assert!(!same_person(&in_front, &known[0]));
        // Two boxes on one small far walker, their keypoints a little apart.
        let far = figure([200.0, 60.0, 214.0, 98.0]);
        let mut again = figure([203.0, 63.0, 214.0, 95.0]);
        again.keypoints.iter_mut().for_each(|k| k[0] += 5.0);
        assert!(same_person(&far, &again));
        let b = follow_box(&decoded[0]).unwrap();
        // The keypoints span x 312–328 and y 105–195; the margin is a tenth of the height.
        for (got, want) in b.iter().zip([303.0, 96.0, 337.0, 204.0]) {
            assert!((got - want).abs() < 0.5, "{b:?}");
        }
    }

    #[test]
    fn everyone_is_followed_into_the_next_frame_until_nothing_confirms_them() {
        let mut missed = MissedPeople::default();
        // A pose of this frame and an admitted missed person.
        missed.follow(&[figure([100.0, 100.0, 140.0, 200.0])], vec![candidate([300.0, 100.0, 340.0, 200.0])]);
        // Next frame, nobody posed, no detector: both are tried, one frame unconfirmed.
        let tried = missed.candidates(&[], None, 0.0);
        assert_eq!(tried.len(), 2);
        assert!(tried.iter().all(|c| c.unconfirmed == 1));
        // A pose with their box accounts for them; a neighbour's overlapping box does not.
        assert_eq!(missed.candidates(&[figure([301.0, 100.0, 341.0, 200.0])], None, 0.0).len(), 1);
        assert_eq!(missed.candidates(&[figure([270.0, 100.0, 320.0, 200.0])], None, 0.0).len(), 2);
        // A detector box on them confirms them; one no pose accounts for is tried too.
        let boxes = [person([304.0, 102.0, 344.0, 202.0]), person([500.0, 100.0, 540.0, 200.0])];
        let tried = missed.candidates(&[figure([100.0, 100.0, 140.0, 200.0])], Some(&boxes), 0.0);
        assert_eq!(
            missed.candidates(&[figure([100.0, 100.0, 140.0, 200.0])], Some(&boxes), 120.0).len(),
            1,
            "too small to try"
        );
        let found: Vec<([f64; 4], usize)> = tried.iter().map(|c| (c.person.bbox, c.unconfirmed)).collect();
        assert_eq!(
            found,
            vec![(boxes[0].bbox, 0), (boxes[1].bbox, 0)],
            "the followed box is the detector's now"
        );

        // Found by their own landmarks frame after frame, but never confirmed: dropped after
        // MAX_UNCONFIRMED frames.
        let mut missed = MissedPeople::default();
        missed.follow(&[], vec![candidate([300.0, 100.0, 340.0, 200.0])]);
        for frame in 1..=MAX_UNCONFIRMED + 1 {
            let tried = missed.candidates(&[], None, 0.0);
            if frame <= MAX_UNCONFIRMED {
                assert_eq!(tried.len(), 1, "frame {frame}");
                assert_eq!(tried[0].unconfirmed, frame);
            } else {
                assert!(tried.is_empty());
            }
            missed.follow(&[], tried);
        }
    }

    #[test]
    fn a_pose_seen_too_little_is_not_followed() {
        let mut pose = figure([0.0, 0.0, 40.0, 100.0]);
        for k in pose.keypoints.iter_mut().skip(3) {
            k[2] = 0.1;
        }
        assert!(follow_box(&pose).is_none());
    }
}
