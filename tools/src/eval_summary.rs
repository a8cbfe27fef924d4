//! Scoring an evaluation (Table I of the paper, per scene, per class and overall).
//!
//! - **Grasp success** = held grasps / grasp attempts, where every grasp action is an attempt
//!   (an unexecutable one is a failure); a push is not a grasp attempt.
//! - **Place success** = objects found resting in the bin after a place (the simulator's
//!   ground truth, sim-only) / held grasps; a run with no held grasp has no place rate.
//! - **Completion** = objects in the bin at the end / objects in the workspace when the run
//!   began; **cleared** = every one of them ended in the bin (VPG's run-level completion,
//!   strictly: knocking an object out of the workspace does not clear it).
//! - **Action efficiency** (VPG) = objects placed (found in the bin by ground truth after a
//!   place) / actions, pushes included; for a grasp-only agent, placed per grasp attempt.
//! - **Pushes** and **objects lost** (knocked out of the workspace, not into the bin; the
//!   simulator's ground truth at the end of the run, sim-only) are counted per run and summed.
//! - Per scene, rates pool its runs (ratios of sums) with a t-interval over runs; per class
//!   and overall, the mean of the scenes' rates with a t-interval **over scenes**, so that
//!   repeating a few scenes cannot narrow it.

use serde::{Deserialize, Serialize};

use ipc_types::records::eval_result::RunResult;

/// A rate with its 95 % interval half-width; `None` where nothing was there to rate.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Rate {
    pub value: f64,
    pub ci95: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// Scene name, class name or "overall".
    pub name: String,
    /// Runs (per scene) or scenes (per class and overall) the rates are over.
    pub count: usize,
    pub grasp_success: Option<Rate>,
    pub place_success: Option<Rate>,
    pub completion: Option<Rate>,
    pub cleared: Option<Rate>,
    /// Objects placed (ground truth) per action, pushes included.
    #[serde(default)]
    pub action_efficiency: Option<Rate>,
    /// Grasp attempts (pushes are not).
    pub attempts: u64,
    /// Every action: grasp attempts and pushes.
    #[serde(default)]
    pub actions: u64,
    #[serde(default)]
    pub pushes: u64,
    pub held: u64,
    pub placed_in_bin: u64,
    pub objects_at_start: u64,
    pub objects_in_bin: u64,
    /// Objects that ended outside both the workspace and the bin (sim-only ground truth).
    pub objects_knocked_out: u64,
    pub errors: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalSummary {
    pub policy: String,
    pub model: Option<String>,
    pub scenes: Vec<Summary>,
    pub classes: Vec<Summary>,
    pub overall: Summary,
}

fn ratio(num: f64, den: f64) -> Option<f64> {
    (den > 0.0).then(|| num / den)
}

/// Two-sided 95 % Student-t quantile for `dof` degrees of freedom.
fn t95(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => 0.0,
        d if d <= 30 => TABLE[d - 1],
        _ => 1.96,
    }
}

/// Half-width of the 95 % interval of the mean of `xs`.
pub fn ci95(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n < 2 {
        return 0.0;
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    t95(n - 1) * (var / n as f64).sqrt()
}

/// Mean and interval of the defined values; `None` when none is.
fn mean_rate(xs: &[Option<f64>]) -> Option<Rate> {
    let v: Vec<f64> = xs.iter().flatten().copied().collect();
    (!v.is_empty()).then(|| Rate {
        value: v.iter().sum::<f64>() / v.len() as f64,
        ci95: ci95(&v),
    })
}

/// A pooled rate over runs with the interval of the per-run rates.
fn pooled(
    runs: &[&RunResult],
    num: fn(&RunResult) -> f64,
    den: fn(&RunResult) -> f64,
) -> Option<Rate> {
    let total = ratio(
        runs.iter().map(|r| num(r)).sum(),
        runs.iter().map(|r| den(r)).sum(),
    )?;
    let per_run: Vec<f64> = runs.iter().filter_map(|r| ratio(num(r), den(r))).collect();
    Some(Rate {
        value: total,
        ci95: ci95(&per_run),
    })
}

fn at_start(r: &RunResult) -> f64 {
    // Results written before the field existed: every object of the scene.
    if r.objects_at_start_in_workspace > 0 {
        r.objects_at_start_in_workspace as f64
    } else {
        r.objects_total as f64
    }
}

/// Every action of a run: its transitions, never fewer than its grasp attempts and pushes.
fn actions(r: &RunResult) -> u64 {
    r.transitions.max(r.attempts + r.pushes)
}

/// VPG's run-level completion, strictly: every object that was in the workspace at the start
/// ended in the bin (an object knocked out of the workspace does not clear it).
fn cleared(r: &RunResult) -> bool {
    r.objects_in_workspace == 0 && f64::from(r.objects_in_bin) >= at_start(r)
}

/// One scene's runs.
pub fn summarise_scene(name: &str, runs: &[&RunResult]) -> Summary {
    let ok: Vec<&RunResult> = runs.iter().copied().filter(|r| r.error.is_none()).collect();
    let sum = |f: fn(&RunResult) -> u64| ok.iter().map(|r| f(r)).sum::<u64>();
    Summary {
        name: name.to_string(),
        count: ok.len(),
        grasp_success: pooled(&ok, |r| r.grasps_held as f64, |r| r.attempts as f64),
        place_success: pooled(
            &ok,
            |r| r.places_in_bin_sim_truth as f64,
            |r| r.grasps_held as f64,
        ),
        completion: pooled(&ok, |r| r.objects_in_bin as f64, at_start),
        cleared: pooled(&ok, |r| f64::from(u8::from(cleared(r))), |_| 1.0),
        action_efficiency: pooled(
            &ok,
            |r| r.places_in_bin_sim_truth as f64,
            |r| actions(r) as f64,
        ),
        attempts: sum(|r| r.attempts),
        actions: sum(actions),
        pushes: sum(|r| r.pushes),
        held: sum(|r| r.grasps_held),
        placed_in_bin: sum(|r| r.places_in_bin_sim_truth),
        objects_at_start: ok.iter().map(|r| at_start(r) as u64).sum(),
        objects_in_bin: sum(|r| r.objects_in_bin as u64),
        objects_knocked_out: sum(|r| r.objects_elsewhere as u64),
        errors: runs.iter().filter_map(|r| r.error.clone()).collect(),
    }
}

/// A group of scenes (a class or all): means over scenes, intervals over scenes.
pub fn summarise_group(name: &str, scenes: &[&Summary]) -> Summary {
    let rate = |f: fn(&Summary) -> Option<Rate>| {
        mean_rate(
            &scenes
                .iter()
                .map(|s| f(s).map(|r| r.value))
                .collect::<Vec<_>>(),
        )
    };
    let sum = |f: fn(&Summary) -> u64| scenes.iter().map(|s| f(s)).sum::<u64>();
    Summary {
        name: name.to_string(),
        count: scenes.iter().filter(|s| s.count > 0).count(),
        grasp_success: rate(|s| s.grasp_success),
        place_success: rate(|s| s.place_success),
        completion: rate(|s| s.completion),
        cleared: rate(|s| s.cleared),
        action_efficiency: rate(|s| s.action_efficiency),
        attempts: sum(|s| s.attempts),
        actions: sum(|s| s.actions),
        pushes: sum(|s| s.pushes),
        held: sum(|s| s.held),
        placed_in_bin: sum(|s| s.placed_in_bin),
        objects_at_start: sum(|s| s.objects_at_start),
        objects_in_bin: sum(|s| s.objects_in_bin),
        objects_knocked_out: sum(|s| s.objects_knocked_out),
        errors: scenes.iter().flat_map(|s| s.errors.clone()).collect(),
    }
}

/// Clutter classes a scene name may carry.
pub const CLASSES: [&str; 4] = ["sparse", "medium", "dense", "packed"];

/// The class of a scene: the first of [`CLASSES`] among its `-`-separated words
/// (`tilted-sparse-01` → `sparse`), else its first word.
pub fn scene_class(name: &str) -> String {
    name.split('-')
        .find(|w| CLASSES.contains(w))
        .or_else(|| name.split('-').next())
        .unwrap_or(name)
        .to_string()
}

fn label(r: &RunResult) -> String {
    if r.scene_name.is_empty() {
        std::path::Path::new(&r.scene)
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| r.scene.clone())
    } else {
        r.scene_name.clone()
    }
}

pub fn summarise_all(policy: &str, model: Option<String>, results: &[RunResult]) -> EvalSummary {
    let mut paths: Vec<&str> = Vec::new();
    for r in results {
        if !paths.contains(&r.scene.as_str()) {
            paths.push(&r.scene);
        }
    }
    let scenes: Vec<Summary> = paths
        .iter()
        .map(|p| {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.scene == *p).collect();
            summarise_scene(&runs.first().map(|r| label(r)).unwrap_or_default(), &runs)
        })
        .collect();
    let mut class_names: Vec<String> = Vec::new();
    for s in &scenes {
        let c = scene_class(&s.name);
        if !class_names.contains(&c) {
            class_names.push(c);
        }
    }
    // Sparse, medium, dense, packed, then any other class in order of appearance.
    class_names.sort_by_key(|c| CLASSES.iter().position(|k| k == c).unwrap_or(CLASSES.len()));
    let classes = class_names
        .iter()
        .map(|c| {
            let members: Vec<&Summary> = scenes
                .iter()
                .filter(|s| scene_class(&s.name) == *c)
                .collect();
            summarise_group(c, &members)
        })
        .collect();
    let all: Vec<&Summary> = scenes.iter().collect();
    EvalSummary {
        policy: policy.to_string(),
        model,
        overall: summarise_group("overall", &all),
        scenes,
        classes,
    }
}

fn cell(r: Option<Rate>) -> String {
    match r {
        Some(r) => format!("{:>6.1} ± {:>5.1}", 100.0 * r.value, 100.0 * r.ci95),
        None => format!("{:>14}", "—"),
    }
}

/// Width of the table's rules.
const RULE: usize = 136;

/// Table I: per scene, per class and overall (%, ± 95 %).
pub fn format_table(s: &EvalSummary) -> String {
    let mut out = format!(
        "policy {}{}\n| {:<12} | {:>4} | {:>14} | {:>14} | {:>14} | {:>14} | {:>5} | {:>7} | {:>6} | {:>14} |\n|{}|\n",
        s.policy,
        s.model
            .as_ref()
            .map_or(String::new(), |m| format!(", model {m}")),
        "scene",
        "n",
        "grasp %",
        "place % (GT)",
        "completion %",
        "cleared %",
        "lost",
        "actions",
        "pushes",
        "action eff. %",
        "-".repeat(RULE)
    );
    let row = |out: &mut String, r: &Summary| {
        out.push_str(&format!(
            "| {:<12} | {:>4} | {} | {} | {} | {} | {:>5} | {:>7} | {:>6} | {} |\n",
            r.name,
            r.count,
            cell(r.grasp_success),
            cell(r.place_success),
            cell(r.completion),
            cell(r.cleared),
            r.objects_knocked_out,
            r.actions,
            r.pushes,
            cell(r.action_efficiency)
        ));
    };
    for r in &s.scenes {
        row(&mut out, r);
        for e in &r.errors {
            out.push_str(&format!("|   error: {e}\n"));
        }
    }
    out.push_str(&format!("|{}|\n", "-".repeat(RULE)));
    for r in s.classes.iter().chain(std::iter::once(&s.overall)) {
        row(&mut out, r);
    }
    out.push_str(
        "n: runs per scene; scenes per class and overall (means over scenes, 95 % t-intervals over scenes).\n\
         place % (GT): objects found in the bin by the simulator's ground truth (sim-only) per held grasp.\n\
         completion % / cleared %: objects present at the start that ended in the bin, and runs that ended with all of them there (sim-only ground truth, scoring only).\n\
         lost: objects that ended outside the workspace and the bin (sim-only ground truth).\n\
         actions: grasp attempts and pushes; grasp % is over grasp attempts only.\n\
         action eff. % (VPG): objects found in the bin per action, pushes included.\n",
    );
    out
}

/// A run result for tests: `start` objects in the workspace, `in_bin` of them placed.
#[cfg(test)]
pub(crate) fn sample_run(
    scene: &str,
    attempts: u64,
    held: u64,
    in_bin: u32,
    start: u32,
) -> RunResult {
    RunResult {
        scene: format!("{scene}.toml"),
        scene_name: scene.into(),
        run: 0,
        policy: "model".into(),
        objects_total: start + 1,
        objects_at_start_in_workspace: start,
        objects_in_bin: in_bin,
        objects_in_workspace: start - in_bin,
        objects_elsewhere: 0,
        attempts,
        grasps_held: held,
        places_ok: held,
        places_in_bin_sim_truth: u64::from(in_bin),
        transitions: attempts,
        pushes: 0,
        invalid: 0,
        protective_stops: 0,
        plan_refusals: 0,
        sim_time_s: 0.0,
        wall_time_s: 0.0,
        error: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(scene: &str, attempts: u64, held: u64, in_bin: u32, start: u32) -> RunResult {
        sample_run(scene, attempts, held, in_bin, start)
    }

    #[test]
    fn scenes_pool_runs_and_groups_average_scenes_with_intervals_over_scenes() {
        let results = vec![
            run("sparse-01", 10, 8, 8, 8),
            run("sparse-01", 10, 6, 5, 8),
            run("flat-sparse-02", 4, 2, 2, 4),
            run("dense-01", 5, 0, 0, 20),
        ];
        let s = summarise_all("model", None, &results);
        assert_eq!(s.scenes.len(), 3);
        assert_eq!(scene_class("tilted-dense-04"), "dense");
        assert_eq!(scene_class("two-objects"), "two");
        let a = &s.scenes[0];
        assert_eq!((a.name.as_str(), a.count), ("sparse-01", 2));
        assert!((a.grasp_success.unwrap().value - 0.7).abs() < 1e-12);
        assert!((a.place_success.unwrap().value - 13.0 / 14.0).abs() < 1e-12);
        assert!((a.completion.unwrap().value - 13.0 / 16.0).abs() < 1e-12);
        assert!((a.cleared.unwrap().value - 0.5).abs() < 1e-12);
        // The dense run held nothing: no place rate rather than 0 %.
        assert_eq!(s.scenes[2].place_success, None);
        assert_eq!(s.scenes[2].grasp_success.unwrap().value, 0.0);
        // Classes: sparse = mean of its two scenes (0.7 and 0.5), interval over 2 scenes.
        let order = summarise_all(
            "m",
            None,
            &[run("dense-01", 1, 0, 0, 1), run("sparse-01", 1, 1, 1, 1)],
        );
        assert_eq!(
            order.classes[0].name, "sparse",
            "sparse before dense whatever the file order"
        );
        let sparse = &s.classes[0];
        assert_eq!((sparse.name.as_str(), sparse.count), ("sparse", 2));
        let g = sparse.grasp_success.unwrap();
        assert!((g.value - 0.6).abs() < 1e-12);
        assert!((g.ci95 - ci95(&[0.7, 0.5])).abs() < 1e-12);
        // Overall: three scenes; the place rate averages only the scenes that held something.
        assert_eq!(s.overall.count, 3);
        assert!((s.overall.grasp_success.unwrap().value - 0.4).abs() < 1e-12);
        let p = s.overall.place_success.unwrap().value;
        assert!((p - (13.0 / 14.0 + 1.0) / 2.0).abs() < 1e-12);
        let t = format_table(&s);
        assert!(t.contains("dense") && t.contains("—"), "{t}");
    }

    #[test]
    fn pushes_are_actions_but_not_grasp_attempts() {
        // 4 grasp attempts, 3 held and placed, and 4 pushes: 8 actions.
        let mut pushed = run("packed-01", 4, 3, 3, 3);
        (pushed.pushes, pushed.transitions) = (4, 8);
        // A grasp-only run: 6 attempts (= actions), 3 placed.
        let grasp_only = run("packed-02", 6, 4, 3, 4);
        let s = summarise_all("model", None, &[pushed, grasp_only]);
        let a = &s.scenes[0];
        assert!(
            (a.grasp_success.unwrap().value - 0.75).abs() < 1e-12,
            "{a:?}"
        );
        assert!((a.action_efficiency.unwrap().value - 3.0 / 8.0).abs() < 1e-12);
        assert_eq!((a.attempts, a.actions, a.pushes), (4, 8, 4));
        let b = &s.scenes[1];
        assert!((b.grasp_success.unwrap().value - 4.0 / 6.0).abs() < 1e-12);
        assert!((b.action_efficiency.unwrap().value - 0.5).abs() < 1e-12);
        assert_eq!(b.pushes, 0);
        // The class: means over its scenes; sums of the counts.
        let c = &s.classes[0];
        assert_eq!(c.name, "packed");
        assert!((c.action_efficiency.unwrap().value - (0.375 + 0.5) / 2.0).abs() < 1e-12);
        assert!((c.grasp_success.unwrap().value - (0.75 + 4.0 / 6.0) / 2.0).abs() < 1e-12);
        assert_eq!((c.attempts, c.actions, c.pushes), (10, 14, 4));
        let t = format_table(&s);
        assert!(t.contains("action eff. %") && t.contains("pushes"), "{t}");
        assert!(t.contains("|       8 |      4 |   37.5 ±"), "{t}");
    }

    #[test]
    fn a_summary_written_before_the_push_fields_still_reads() {
        let s = summarise_all("model", None, &[run("sparse-01", 4, 2, 2, 2)]);
        let mut v = serde_json::to_value(&s).unwrap();
        for key in ["action_efficiency", "actions", "pushes"] {
            v["overall"].as_object_mut().unwrap().remove(key);
        }
        let old: EvalSummary = serde_json::from_value(v).unwrap();
        assert_eq!(old.overall.action_efficiency, None);
        assert_eq!(old.overall.grasp_success, s.overall.grasp_success);
        assert_eq!((old.overall.actions, old.overall.pushes), (0, 0));
    }

    #[test]
    fn ci95_matches_a_hand_computation() {
        // mean 0.5, sd 0.1 over 5 runs: 2.776 · 0.1 / √5.
        let xs = [0.4, 0.5, 0.6, 0.5, 0.5];
        let sd = (0.02f64 / 4.0).sqrt();
        assert!((ci95(&xs) - 2.776 * sd / 5f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn errors_are_kept_out_of_the_rates() {
        let mut bad = run("a", 0, 0, 0, 0);
        bad.error = Some("scene failed to load".into());
        let s = summarise_all("random", None, &[run("a", 2, 1, 1, 2), bad]);
        assert_eq!(s.scenes[0].count, 1);
        assert_eq!(s.scenes[0].errors.len(), 1);
        assert!(format_table(&s).contains("scene failed to load"));
    }
}
