//! `qpick report --eval A B …`: the README's Table I per class, one row per (suite, policy,
//! class), from what `qpick eval` wrote: its `results.jsonl` (one line per run, re-scored here)
//! or its `--json` summary. No figure is copied by hand.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::eval_summary::{EvalSummary, Rate};

fn pct(r: Option<Rate>) -> String {
    r.map_or("—".into(), |r| {
        format!("{:.1} ± {:.1}", 100.0 * r.value, 100.0 * r.ci95)
    })
}

/// A markdown table: suite (the file's name), policy, class, and the rates.
pub fn table(files: &[(String, EvalSummary)]) -> String {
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

/// Reads `results.jsonl` files (labelled by their directory's name) or `qpick eval --json`
/// outputs (labelled by their file stem).
pub fn read(paths: &[PathBuf]) -> Result<Vec<(String, EvalSummary)>> {
    paths
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            if p.extension().is_some_and(|e| e == "jsonl") {
                let runs: Vec<crate::eval_summary::RunResult> = text
                    .lines()
                    .enumerate()
                    .filter(|(_, l)| !l.trim().is_empty())
                    .map(|(i, l)| {
                        serde_json::from_str(l).with_context(|| {
                            format!("{}:{}: not a `qpick eval` result line", p.display(), i + 1)
                        })
                    })
                    .collect::<Result<_>>()?;
                let policy = runs.first().map(|r| r.policy.clone()).unwrap_or_default();
                let label = p
                    .parent()
                    .and_then(|d| d.file_name())
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default();
                let s = crate::eval_summary::summarise_all(&policy, None, &runs);
                return Ok((label, s));
            }
            let f: EvalSummary = serde_json::from_str(&text)
                .with_context(|| format!("{}: not the JSON of `qpick eval --json`", p.display()))?;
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

    fn s_run() -> RunResult {
        let mut r = crate::eval_summary::sample_run("flat-sparse-01", 4, 1, 1, 2);
        r.policy = "heuristic".into();
        r
    }

    #[test]
    fn a_summary_round_trips_through_json_into_the_table() {
        let s = summarise_all("heuristic", None, &[s_run()]);
        let json = serde_json::to_string(&s).unwrap();
        let f: EvalSummary = serde_json::from_str(&json).unwrap();
        let t = table(&[("flat".into(), f)]);
        assert!(t.contains("| flat | heuristic | sparse | 1 | 25.0 ± 0.0 | 100.0 ± 0.0 | 50.0 ± 0.0 | 0.0 ± 0.0 | 4 | 0 |"), "{t}");
        // The same from a results file, re-scored.
        let dir = std::env::temp_dir().join(format!("report-{}", std::process::id()));
        let sub = dir.join("heuristic-flat");
        std::fs::create_dir_all(&sub).unwrap();
        let line = serde_json::to_string(&s_run()).unwrap();
        std::fs::write(sub.join("results.jsonl"), format!("{line}\n")).unwrap();
        let files = read(&[sub.join("results.jsonl")]).unwrap();
        assert_eq!(files[0].0, "heuristic-flat");
        assert!(table(&files).contains("| heuristic-flat | heuristic | sparse | 1 | 25.0 ± 0.0 |"));
        std::fs::write(sub.join("results.jsonl"), "{\n").unwrap();
        let e = read(&[sub.join("results.jsonl")]).unwrap_err().to_string();
        assert!(e.contains("results.jsonl:1"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(t.contains("| flat | heuristic | overall |"));
    }
}
