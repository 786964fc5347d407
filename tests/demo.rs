//! The demo's comparison of the baseline and the full method.

use mocap::eval::PersonMetrics;
use mocap::pipeline::demo::compare_people;

fn person(truth_id: usize, preset: &str, height_error_pct: f64) -> PersonMetrics {
    PersonMetrics {
        truth_id,
        preset: preset.into(),
        predicted_id: Some(truth_id),
        frames_evaluated: 10,
        mrpe_mm: 0.0,
        mpjpe_rel_mm: 0.0,
        height_true_m: 1.0,
        height_pred_m: 1.0,
        height_error_pct,
        root_along_ray_mm: 0.0,
        root_across_ray_mm: 0.0,
    }
}

/// The demo printed the full method's people in the baseline's order (by place in the list), so
/// a list in another order, or one missing someone, put one person's full-method error on
/// another's line.
#[test]
fn demo_prints_the_full_methods_people_in_the_baselines_order_instead_of_matching_by_id() {
    let baseline = [person(0, "adult_male", 1.0), person(1, "adult_female", 2.0), person(2, "child", 3.0)];
    let full = [person(2, "child", -30.0), person(0, "adult_male", -10.0)];
    let rows = compare_people(&baseline, &full, |p| p.height_error_pct);
    let expected = [("adult_male", 1.0, -10.0), ("adult_female", 2.0, f64::NAN), ("child", 3.0, -30.0)];
    assert_eq!(rows.len(), expected.len());
    for ((preset, b, f), (want_preset, want_b, want_f)) in rows.iter().zip(expected) {
        assert_eq!((preset.as_str(), *b), (want_preset, want_b));
        assert!(*f == want_f || (f.is_nan() && want_f.is_nan()), "{preset}: full {f}, expected {want_f}");
    }
}
