//! `qpick report --eval A B …`: the README's Table I per class, one row per (suite, policy,
//! class), from what `qpick eval` wrote: its `results.jsonl` (one line per run, re-scored here)
//! or its `--json` summary. No figure is copied by hand.
//!
//! Grasp % is over grasp attempts only (a push is not one); `attempts` are grasp attempts;
//! `actions` are every action, pushes included; action eff. % (VPG) is objects placed per
//! action; `lost` is the objects knocked out of the workspace (sim-only ground truth).

use std::path::PathBuf;

use anyhow::{Context, Result};

use ipc_types::records::eval_result::{read_results, RESULTS_FILE};
use ipc_types::records::BadLine;

use crate::eval_summary::{EvalSummary, Rate};

fn pct(r: Option<Rate>) -> String {
    r.map_or("—".into(), |r| {
        format!("{:.1} ± {:.1}", 100.0 * r.value, 100.0 * r.ci95)
    })
}

/// A markdown table: suite (the file's name), policy, class, and the rates; the columns after
/// `lost` came with pushes (a grasp-only run has as many actions as attempts, no push).
pub fn table(files: &[(String, EvalSummary)]) -> String {
    let mut out = String::from(
        "| suite | policy | class | scenes | grasp % | place % (GT) | completion % (GT) | cleared % (GT) | attempts | lost (GT) | actions | pushes | action eff. % |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (suite, f) in files {
        for r in f.classes.iter().chain(std::iter::once(&f.overall)) {
            out.push_str(&format!(
                "| {suite} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                f.policy,
                r.name,
                r.count,
                pct(r.grasp_success),
                pct(r.place_success),
                pct(r.completion),
                pct(r.cleared),
                r.attempts,
                r.objects_knocked_out,
                r.actions,
                r.pushes,
                pct(r.action_efficiency)
            ));
        }
    }
    out
}

/// Several results files as seeds of one recipe on one suite: per class, each seed's grasp and
/// completion rates and their mean ± sd and range over the seeds (`qpick report --seeds`);
/// with a `baseline` (another policy on the same suite) its grasp rate and the seeds' mean
/// minus it. Then each seed's action efficiency (objects placed per action, pushes included)
/// with its spread, and each seed's pushes.
pub fn seeds_table(
    files: &[(String, EvalSummary)],
    baseline: Option<&(String, EvalSummary)>,
) -> String {
    use crate::training_log::Spread;
    let mut classes: Vec<String> = Vec::new();
    for (_, f) in files {
        for c in f.classes.iter().chain(std::iter::once(&f.overall)) {
            if !classes.contains(&c.name) {
                classes.push(c.name.clone());
            }
        }
    }
    let labels: Vec<&str> = files.iter().map(|(l, _)| l.as_str()).collect();
    let mut out = format!(
        "| class | grasp % per seed ({}) | grasp % mean ± sd (range) | completion % (GT) per seed | completion % (GT) mean ± sd (range) |",
        labels.join(", ")
    );
    if let Some((label, _)) = baseline {
        out.push_str(&format!(" {label} grasp % | mean − {label} |"));
    }
    out.push_str(" action eff. % per seed | action eff. % mean ± sd (range) | pushes per seed |\n");
    out.push_str(match baseline {
        Some(_) => "|---|---|---:|---|---:|---:|---:|---|---:|---|\n",
        None => "|---|---|---:|---|---:|---|---:|---|\n",
    });
    let spread = |v: &[f64]| {
        Spread::of(v).map_or("—".to_string(), |s| {
            format!(
                "{:.1} ± {:.1} ({:.1}–{:.1})",
                100.0 * s.mean,
                100.0 * s.sd,
                100.0 * s.min,
                100.0 * s.max
            )
        })
    };
    let each = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.1}", 100.0 * x))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    for class in classes {
        let rows: Vec<&crate::eval_summary::Summary> = files
            .iter()
            .filter_map(|(_, f)| {
                f.classes
                    .iter()
                    .chain(std::iter::once(&f.overall))
                    .find(|c| c.name == class)
            })
            .collect();
        let grasp: Vec<f64> = rows
            .iter()
            .filter_map(|r| r.grasp_success.map(|g| g.value))
            .collect();
        let completion: Vec<f64> = rows
            .iter()
            .filter_map(|r| r.completion.map(|g| g.value))
            .collect();
        out.push_str(&format!(
            "| {class} | {} | {} | {} | {} |",
            each(&grasp),
            spread(&grasp),
            each(&completion),
            spread(&completion)
        ));
        if let Some((_, b)) = baseline {
            let base = b
                .classes
                .iter()
                .chain(std::iter::once(&b.overall))
                .find(|c| c.name == class)
                .and_then(|c| c.grasp_success)
                .map(|g| g.value);
            let mean = Spread::of(&grasp).map(|s| s.mean);
            let cell = |v: Option<f64>, sign: bool| {
                v.map_or("—".to_string(), |v| match sign {
                    true => format!("{:+.1}", 100.0 * v),
                    false => format!("{:.1}", 100.0 * v),
                })
            };
            let diff = mean.zip(base).map(|(m, b)| m - b);
            out.push_str(&format!(" {} | {} |", cell(base, false), cell(diff, true)));
        }
        let efficiency: Vec<f64> = rows
            .iter()
            .filter_map(|r| r.action_efficiency.map(|g| g.value))
            .collect();
        let pushes: Vec<String> = rows.iter().map(|r| r.pushes.to_string()).collect();
        out.push_str(&format!(
            " {} | {} | {} |\n",
            each(&efficiency),
            spread(&efficiency),
            pushes.join(" / ")
        ));
    }
    out
}

/// Reads `results.jsonl` files (labelled by their directory's name; an evaluation directory
/// stands for its `results.jsonl`) or `qpick eval --json` outputs (labelled by their file stem).
pub fn read(paths: &[PathBuf]) -> Result<Vec<(String, EvalSummary)>> {
    paths
        .iter()
        .map(|p| {
            let joined;
            let p = if p.is_dir() {
                joined = p.join(RESULTS_FILE);
                &joined
            } else {
                p
            };
            if p.extension().is_some_and(|e| e == "jsonl") {
                let runs = read_results(p, BadLine::Fail)?;
                let policy = runs.first().map(|r| r.policy.clone()).unwrap_or_default();
                let label = p
                    .parent()
                    .and_then(|d| d.file_name())
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default();
                let s = crate::eval_summary::summarise_all(&policy, None, &runs);
                return Ok((label, s));
            }
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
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
    use crate::eval_summary::summarise_all;
    use ipc_types::records::eval_result::RunResult;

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
        assert!(t.contains("| flat | heuristic | sparse | 1 | 25.0 ± 0.0 | 100.0 ± 0.0 | 50.0 ± 0.0 | 0.0 ± 0.0 | 4 | 0 | 4 | 0 | 25.0 ± 0.0 |"), "{t}");
        // The same from a results file, re-scored.
        let dir = std::env::temp_dir().join(format!("report-{}", std::process::id()));
        let sub = dir.join("heuristic-flat");
        std::fs::create_dir_all(&sub).unwrap();
        let line = serde_json::to_string(&s_run()).unwrap();
        std::fs::write(sub.join("results.jsonl"), format!("{line}\n")).unwrap();
        let files = read(&[sub.join("results.jsonl")]).unwrap();
        assert_eq!(files[0].0, "heuristic-flat");
        // The directory stands for its results file.
        assert_eq!(read(std::slice::from_ref(&sub)).unwrap(), files);
        assert!(table(&files).contains("| heuristic-flat | heuristic | sparse | 1 | 25.0 ± 0.0 |"));
        std::fs::write(sub.join("results.jsonl"), "{\n").unwrap();
        let e = read(&[sub.join("results.jsonl")]).unwrap_err().to_string();
        assert!(e.contains("results.jsonl:1"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(t.contains("| flat | heuristic | overall |"));
    }

    #[test]
    fn seeds_table_spreads_each_class_over_the_files() {
        let mut a = crate::eval_summary::sample_run("flat-sparse-01", 4, 2, 2, 2);
        a.policy = "model".into();
        let mut b = crate::eval_summary::sample_run("flat-sparse-01", 4, 4, 4, 4);
        b.policy = "model".into();
        let files = vec![
            ("s1".to_string(), summarise_all("model", None, &[a])),
            ("s2".to_string(), summarise_all("model", None, &[b])),
        ];
        let t = seeds_table(&files, None);
        assert!(t.contains("(s1, s2)"), "{t}");
        assert!(
            t.contains("| sparse | 50.0 / 100.0 | 75.0 ± 35.4 (50.0–100.0) |"),
            "{t}"
        );
        let mut h = crate::eval_summary::sample_run("flat-sparse-01", 4, 4, 4, 4);
        h.policy = "heuristic".into();
        let base = ("heur".to_string(), summarise_all("heuristic", None, &[h]));
        let t = seeds_table(&files, Some(&base));
        assert!(t.contains("heur grasp % | mean − heur |"), "{t}");
        assert!(t.contains("| 100.0 | -25.0 |"), "{t}");
        assert!(
            t.contains("| 50.0 / 100.0 | 75.0 ± 35.4 (50.0–100.0) | 0 / 0 |"),
            "{t}"
        );
    }

    #[test]
    fn pushes_count_as_actions_in_the_table_not_as_grasp_attempts() {
        let mut r = crate::eval_summary::sample_run("packed-01", 4, 2, 2, 4);
        (r.pushes, r.transitions) = (4, 8);
        let files = vec![("packed".to_string(), summarise_all("model", None, &[r]))];
        let t = table(&files);
        assert!(
            t.contains("| packed | model | packed | 1 | 50.0 ± 0.0 | 100.0 ± 0.0 | 50.0 ± 0.0 | 0.0 ± 0.0 | 4 | 0 | 8 | 4 | 25.0 ± 0.0 |"),
            "{t}"
        );
        let t = seeds_table(&files, None);
        assert!(t.contains("| 25.0 | 25.0 ± 0.0 (25.0–25.0) | 4 |"), "{t}");
    }
}
