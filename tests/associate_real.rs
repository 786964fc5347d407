//! Association on real footage: two pedestrians of the shared street clip cross
//! (tests/fixtures/video/street-crossing.mp4, frames 282–313: a man in a dark jacket and jeans
//! walks right, a person in a black coat and black trousers walks left, and they pass at about
//! frame 295, the man in front). Keypoints and motion alone let the online tracker go on with the
//! man on the coat's track; the coat's colours differ from the jacket-and-jeans', so the track is
//! split where they change and the two are never one person.

use std::path::Path;

use mocap::associate::{AssociateConfig, Tracks, associate};
use mocap::body::BodyModel;
use mocap::perceive::manifest::Manifest;
use mocap::perceive::{PerceiveConfig, perceive};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Where each was seen (frame of the cut, keypoints' centre in pixels), from the tracker's own
/// poses and checked by eye on the frames. Frame 13 (the crossing itself, where the two overlap)
/// is left out.
const COAT: [(usize, [f32; 2]); 5] = [
    (4, [333.0, 185.0]),
    (7, [315.0, 184.0]),
    (10, [295.0, 185.0]),
    (16, [266.0, 183.0]),
    (19, [245.0, 184.0]),
];
const JEANS: [(usize, [f32; 2]); 3] = [(16, [300.0, 190.0]), (22, [333.0, 173.0]), (26, [358.0, 180.0])];

/// The people whose confident keypoints are centred within 10 px of each sighting.
fn holders(tracks: &Tracks, sightings: &[(usize, [f32; 2])]) -> Vec<usize> {
    let mut ids: Vec<usize> = sightings
        .iter()
        .map(|&(t, [x, y])| {
            let near = tracks.people.iter().find(|p| {
                let frame = &p.frames[t];
                let seen: Vec<[f32; 3]> = frame.keypoints.iter().copied().filter(|k| k[2] > 0.3).collect();
                if !frame.valid || seen.is_empty() {
                    return false;
                }
                let n = seen.len() as f32;
                let (cx, cy) =
                    (seen.iter().map(|k| k[0]).sum::<f32>() / n, seen.iter().map(|k| k[1]).sum::<f32>() / n);
                (cx - x).hypot(cy - y) < 10.0
            });
            near.unwrap_or_else(|| panic!("nobody tracked at {x}, {y} in frame {t}")).id
        })
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

#[test]
fn two_people_who_cross_are_kept_apart_by_their_colours() {
    let video = repo().join("tests/fixtures/video/street-crossing.mp4");
    let manifest = Manifest::load(&repo().join("models/default/manifest.toml")).unwrap();
    let config = PerceiveConfig {
        body_model: Some(repo().join("models/body/open-body.npz")),
        ..PerceiveConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    perceive(&video, &manifest, dir.path(), &config).unwrap();
    let obs = mocap::observe::read_cache(dir.path()).unwrap();
    let described = obs.detections.iter().flat_map(|f| &f.poses).filter(|p| p.appearance.is_some()).count();
    let poses: usize = obs.detections.iter().map(|f| f.poses.len()).sum();
    assert!(described as f64 >= 0.9 * poses as f64, "{described} of {poses} poses have colours");
    let model = BodyModel::load(&repo().join("models/body/open-body.npz")).unwrap();

    let tracks = associate(&obs, &model, &AssociateConfig::for_cache(&obs.meta)).unwrap();
    let (coat, jeans) = (holders(&tracks, &COAT), holders(&tracks, &JEANS));
    assert!(
        coat.iter().all(|id| !jeans.contains(id)),
        "coat {coat:?}, jeans {jeans:?}: one person holds both"
    );

    // Without the colours the tracker does take one for the other (what this guards against).
    let blind = AssociateConfig { appearance_change: f64::INFINITY, ..AssociateConfig::for_cache(&obs.meta) };
    let tracks = associate(&obs, &model, &blind).unwrap();
    let (coat, jeans) = (holders(&tracks, &COAT), holders(&tracks, &JEANS));
    assert!(coat.iter().any(|id| jeans.contains(id)), "coat {coat:?}, jeans {jeans:?}");
}
