//! The `mocap bench fit` table: one row of metrics per scene, seed and variant, as Markdown. The
//! fits themselves are driven by [`crate::pipeline::bench`].

use serde::Serialize;

use super::Metrics;

/// One fit of one scene and seed.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub scene: String,
    pub seed: u64,
    pub variant: String,
    pub seconds: f64,
    pub metrics: Metrics,
}

/// The rows as a Markdown table: one line per scene, seed and variant, then the mean over seeds
/// of each scene and variant.
pub fn markdown(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "| scene | seed | variant | MRPE mm | MPJPE mm | PCK abs % | root AP@25 % | recall@25 % | e_smooth mm | skating % | worst height err % | s |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let line = |scene: &str, seed: &str, variant: &str, rows: &[&BenchRow]| {
        let mean = |f: &dyn Fn(&BenchRow) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
        format!(
            "| {scene} | {seed} | {variant} | {:.0} | {:.0} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:+.1} | {:.1} |\n",
            mean(&|r| r.metrics.mrpe_mm),
            mean(&|r| r.metrics.mpjpe_rel_mm),
            mean(&|r| 100.0 * r.metrics.pck_abs_150),
            mean(&|r| 100.0 * r.metrics.root_ap_25),
            mean(&|r| 100.0 * r.metrics.root_recall_25),
            mean(&|r| r.metrics.e_smooth_mm),
            mean(&|r| 100.0 * r.metrics.foot_skating),
            mean(&|r| worst_height_error(&r.metrics)),
            mean(&|r| r.seconds),
        )
    };
    for r in rows {
        out += &line(&r.scene, &r.seed.to_string(), &r.variant, &[r]);
    }
    let mut groups: Vec<(&str, &str)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.scene.as_str(), r.variant.as_str())) {
            groups.push((&r.scene, &r.variant));
        }
    }
    for (scene, variant) in groups {
        let members: Vec<&BenchRow> =
            rows.iter().filter(|r| r.scene == scene && r.variant == variant).collect();
        if members.len() > 1 {
            out += &line(scene, "mean", variant, &members);
        }
    }
    out
}

/// The signed height error of the person whose height is furthest off, percent.
pub fn worst_height_error(metrics: &Metrics) -> f64 {
    metrics
        .people
        .iter()
        .map(|p| p.height_error_pct)
        .filter(|e| e.is_finite())
        .max_by(|a, b| a.abs().total_cmp(&b.abs()))
        .unwrap_or(f64::NAN)
}
