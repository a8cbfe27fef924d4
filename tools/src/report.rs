//! `qpick report --eval A.json B.json …`: the README's Table I per class from the JSON that
//! `qpick eval --json` wrote, one row per (policy, class), so that no figure is copied by hand.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::eval_summary::{EvalSummary, Summary};

/// One evaluation summary read back (only the fields the table needs).
#[derive(Debug, Clone, serde::Deserialize)]
pub struct SummaryFile {
    pub policy: String,
    pub model: Option<String>,
    pub classes: Vec<RowIn>,
    pub overall: RowIn,
}

#[derive(Debug, Clone, serde::Deserialize)]
pub struct RowIn {
    pub name: String,
    pub count: usize,
    pub grasp_success: Option<RateIn>,
    pub place_success: Option<RateIn>,
    pub completion: Option<RateIn>,
    pub cleared: Option<RateIn>,
    pub attempts: u64,
    pub objects_knocked_out: u64,
}

#[derive(Debug, Clone, Copy, serde::Deserialize)]
pub struct RateIn {
    pub value: f64,
    pub ci95: f64,
}

impl From<&Summary> for RowIn {
    fn from(s: &Summary) -> Self {
        let r = |x: Option<crate::eval_summary::Rate>| {
            x.map(|x| RateIn {
                value: x.value,
                ci95: x.ci95,
            })
        };
        Self {
            name: s.name.clone(),
            count: s.count,
            grasp_success: r(s.grasp_success),
            place_success: r(s.place_success),
            completion: r(s.completion),
            cleared: r(s.cleared),
            attempts: s.attempts,
            objects_knocked_out: s.objects_knocked_out,
        }
    }
}

impl From<&EvalSummary> for SummaryFile {
    fn from(s: &EvalSummary) -> Self {
        Self {
            policy: s.policy.clone(),
            model: s.model.clone(),
            classes: s.classes.iter().map(RowIn::from).collect(),
            overall: RowIn::from(&s.overall),
        }
    }
}

fn pct(r: Option<RateIn>) -> String {
    r.map_or("—".into(), |r| {
        format!("{:.1} ± {:.1}", 100.0 * r.value, 100.0 * r.ci95)
    })
}

/// A markdown table: suite (the file's name), policy, class, and the rates.
pub fn table(files: &[(String, SummaryFile)]) -> String {
    let mut out = String::from(
        "| suite | policy | class | scenes | grasp % | place % (GT) | completion % | cleared % | attempts | lost |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (suite, f) in files {
        for r in f.classes.iter().chain(std::iter::once(&f.overall)) {
            out.push_str(&format!(
                "| {suite} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                f.policy,
                r.name,
                r.count,
                pct(r.grasp_success),
                pct(r.place_success),
                pct(r.completion),
                pct(r.cleared),
                r.attempts,
                r.objects_knocked_out
            ));
        }
    }
    out
}

/// Reads `qpick eval --json` outputs; the suite label is the file stem.
pub fn read(paths: &[PathBuf]) -> Result<Vec<(String, SummaryFile)>> {
    paths
        .iter()
        .map(|p| {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            let f: SummaryFile = serde_json::from_str(&text).with_context(|| {
                format!("{}: not the JSON of `qpick eval --json`", p.display())
            })?;
            let label = p
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            Ok((label, f))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval_summary::{summarise_all, RunResult};

    #[test]
    fn a_summary_round_trips_through_json_into_the_table() {
        let r = RunResult {
            scene: "s.toml".into(),
            scene_name: "flat-sparse-01".into(),
            run: 0,
            policy: "heuristic".into(),
            objects_total: 2,
            objects_at_start_in_workspace: 2,
            objects_in_bin: 1,
            objects_in_workspace: 1,
            objects_elsewhere: 0,
            attempts: 4,
            grasps_held: 1,
            places_ok: 1,
            places_in_bin_sim_truth: 1,
            transitions: 4,
            invalid: 0,
            protective_stops: 0,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            error: None,
        };
        let s = summarise_all("heuristic", None, &[r]);
        let json = serde_json::to_string(&s).unwrap();
        let f: SummaryFile = serde_json::from_str(&json).unwrap();
        let t = table(&[("flat".into(), f)]);
        assert!(t.contains("| flat | heuristic | sparse | 1 | 25.0 ± 0.0 | 100.0 ± 0.0 | 50.0 ± 0.0 | 0.0 ± 0.0 | 4 | 0 |"), "{t}");
        assert!(t.contains("| flat | heuristic | overall |"));
    }
}
