//! The `mocap bench fit` table: one row of metrics per scene, seed and variant, as Markdown. The
//! fits themselves are driven by [`crate::pipeline::bench`].

use serde::Serialize;

use super::Metrics;

/// One fit of one scene and seed.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub scene: String,
    pub seed: u64,
    /// A seed no parameter was chosen on (`mocap bench fit --held-out`).
    pub held_out: bool,
    pub variant: String,
    pub seconds: f64,
    pub metrics: Metrics,
}

/// The rows as a Markdown table: one line per scene, seed and variant, then the mean over seeds
/// of each scene and variant — the held-out seeds' apart, as "held-out mean".
pub fn markdown(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "| scene | seed | variant | MRPE mm | MPJPE mm | PCK abs % | root AP@25 % | recall@25 % | e_smooth mm | skating % | worst height err % | missed % | ID switches | s |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let line = |scene: &str, seed: &str, variant: &str, rows: &[&BenchRow]| {
        // The mean over the rows where the metric is defined (foot skating is not where nobody
        // has a planted frame to judge, a height where nobody was matched); "—" where none is.
        let mean = |f: &dyn Fn(&BenchRow) -> f64| {
            let values: Vec<f64> = rows.iter().map(|r| f(r)).filter(|v| v.is_finite()).collect();
            (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
        };
        let cell = |value: Option<f64>, decimals: usize, signed: bool| match value {
            Some(v) if signed => format!("{v:+.decimals$}"),
            Some(v) => format!("{v:.decimals$}"),
            None => "—".to_owned(),
        };
        let cells = [
            cell(mean(&|r| r.metrics.mrpe_mm), 0, false),
            cell(mean(&|r| r.metrics.mpjpe_rel_mm), 0, false),
            cell(mean(&|r| 100.0 * r.metrics.pck_abs_150), 1, false),
            cell(mean(&|r| 100.0 * r.metrics.root_ap_25), 1, false),
            cell(mean(&|r| 100.0 * r.metrics.root_recall_25), 1, false),
            cell(mean(&|r| r.metrics.e_smooth_mm), 1, false),
            cell(mean(&|r| 100.0 * r.metrics.foot_skating), 1, false),
            cell(mean(&|r| worst_height_error(&r.metrics)), 1, true),
            cell(mean(&|r| 100.0 * (1.0 - r.metrics.coverage)), 1, false),
            cell(mean(&|r| r.metrics.identity_switches as f64), 1, false),
            cell(mean(&|r| r.seconds), 1, false),
        ];
        format!("| {scene} | {seed} | {variant} | {} |\n", cells.join(" | "))
    };
    for r in rows {
        let seed = if r.held_out { format!("{} (held out)", r.seed) } else { r.seed.to_string() };
        out += &line(&r.scene, &seed, &r.variant, &[r]);
    }
    let mut groups: Vec<(&str, &str, bool)> = Vec::new();
    for r in rows {
        let key = (r.scene.as_str(), r.variant.as_str(), r.held_out);
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    groups.sort_by_key(|g| g.2);
    for (scene, variant, held_out) in groups {
        let members: Vec<&BenchRow> = rows
            .iter()
            .filter(|r| r.scene == scene && r.variant == variant && r.held_out == held_out)
            .collect();
        if members.len() > 1 {
            out += &line(scene, if held_out { "held-out mean" } else { "mean" }, variant, &members);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(seed: u64, held_out: bool, mrpe_mm: f64) -> BenchRow {
        let metrics = Metrics {
            mrpe_mm,
            mpjpe_rel_mm: 0.0,
            pck_rel_150: 0.0,
            pck_abs_150: 0.0,
            root_recall_25: 0.0,
            root_precision_25: 0.0,
            root_ap_25: 0.0,
            e_smooth_mm: 0.0,
            accel_mm: 0.0,
            foot_skating: 0.0,
            floor_penetration_mm: 0.0,
            foot_floor_mm: 0.0,
            coverage: 1.0,
            phantom_observed: 0,
            phantom_filled: 0,
            identity_switches: 0,
            floor_tilt_error_deg: None,
            camera_height_error_pct: None,
            people: Vec::new(),
        };
        BenchRow { scene: "captured".into(), seed, held_out, variant: "full".into(), seconds: 1.0, metrics }
    }

    #[test]
    fn held_out_seeds_are_averaged_apart() {
        let table =
            markdown(&[row(1, false, 100.0), row(2, false, 200.0), row(7, true, 500.0), row(8, true, 700.0)]);
        let line =
            |label: &str| table.lines().find(|l| l.contains(&format!("| {label} |"))).unwrap().to_owned();
        assert!(line("mean").contains("| 150 |"), "{table}");
        assert!(line("held-out mean").contains("| 600 |"), "{table}");
        assert!(line("7 (held out)").contains("| 500 |"), "{table}");
    }

    /// Hard seed 71's runs had no planted frame for skating to judge: its row printed NaN, and
    /// so would every mean it joined.
    #[test]
    fn an_undefined_metric_is_a_dash_and_the_means_skip_it() {
        let mut undefined = row(1, false, 100.0);
        undefined.metrics.foot_skating = f64::NAN;
        let mut defined = row(2, false, 300.0);
        defined.metrics.foot_skating = 0.25;
        let table = markdown(&[undefined, defined]);
        assert!(!table.contains("NaN"), "{table}");
        let line =
            |label: &str| table.lines().find(|l| l.contains(&format!("| {label} |"))).unwrap().to_owned();
        let skating = |l: String| l.split('|').map(str::trim).nth(10).unwrap().to_owned();
        assert_eq!(skating(line("1")), "—", "{table}");
        assert_eq!(skating(line("mean")), "25.0", "{table}");
        assert!(line("mean").contains("| 200 |"), "{table}");
    }
}
