//! Training figures from a training log (`training.csv`, one row per iteration; see
//! `ipc_types::records::training_log`): the rolling grasp-success curve of the paper's Fig. 3 and
//! the figures the README and a model's sidecar quote, all computed here, none typed in.
//! Every row is an attempt; an unexecutable action is a failed one.

use std::collections::VecDeque;

use ipc_types::records::training_log::TrainingRow;
use serde::Serialize;

/// Rolling grasp statistics over the last `window` attempts (and, separately, the last
/// `window` greedy attempts).
#[derive(Debug, Clone, Default)]
pub struct Rolling {
    window: usize,
    all: VecDeque<bool>,
    greedy: VecDeque<bool>,
}

impl Rolling {
    pub fn new(window: usize) -> Rolling {
        Rolling {
            window,
            ..Default::default()
        }
    }

    pub fn push(&mut self, row: &TrainingRow) {
        if !row.attempted {
            return;
        }
        push_window(&mut self.all, row.held, self.window);
        if !row.explored {
            push_window(&mut self.greedy, row.held, self.window);
        }
    }

    /// Success over the window; before the window is full, scaled by n/window as the paper's
    /// Fig. 3 does (so early luck does not read as a high rate).
    pub fn success(&self) -> f64 {
        scaled_rate(&self.all, self.window)
    }

    pub fn greedy_success(&self) -> f64 {
        scaled_rate(&self.greedy, self.window)
    }

    /// Plain success rate of the greedy attempts in the window (not scaled).
    pub fn greedy_rate(&self) -> Option<f64> {
        (!self.greedy.is_empty())
            .then(|| self.greedy.iter().filter(|h| **h).count() as f64 / self.greedy.len() as f64)
    }

    pub fn attempts(&self) -> usize {
        self.all.len()
    }
}

fn push_window(q: &mut VecDeque<bool>, v: bool, window: usize) {
    if q.len() == window {
        q.pop_front();
    }
    q.push_back(v);
}

fn scaled_rate(q: &VecDeque<bool>, window: usize) -> f64 {
    q.iter().filter(|h| **h).count() as f64 / window.max(1) as f64
}

/// One point of the curve per iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub iteration: u64,
    pub success: f64,
    pub greedy_success: Option<f64>,
}

/// The rolling curves (window 200).
pub fn success_curve(rows: &[TrainingRow]) -> Vec<CurvePoint> {
    let mut rolling = Rolling::new(200);
    rows.iter()
        .map(|r| {
            rolling.push(r);
            CurvePoint {
                iteration: r.iteration,
                success: rolling.success(),
                greedy_success: rolling.greedy_rate(),
            }
        })
        .collect()
}

/// The rolling figures at one iteration.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct FiguresAt {
    pub iteration: u64,
    /// Grasp success over the last 200 attempts.
    pub success_last_200: f64,
    /// Grasp success over the last 200 greedy (non-exploring) attempts.
    pub greedy_success_last_200: Option<f64>,
}

/// What a training log says.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrainingFigures {
    pub iterations: usize,
    pub held: usize,
    pub placed: usize,
    pub explored: usize,
    /// At 1,000 and 3,000 iterations (where the log reaches them) and at its end.
    pub at: Vec<FiguresAt>,
    /// Best 200-attempt window over the run.
    pub best_success_last_200: f64,
    /// Success over the last 1,000 attempts (all, and greedy only): a steadier end figure
    /// than one 200-attempt window, for comparing seeds and recipes.
    pub success_last_1000: f64,
    pub greedy_success_last_1000: Option<f64>,
    pub final_epsilon: f32,
}

pub fn figures(rows: &[TrainingRow]) -> TrainingFigures {
    let curve = success_curve(rows);
    let mut at = Vec::new();
    let mut marks: Vec<u64> = [1000u64, 3000]
        .into_iter()
        .filter(|&m| rows.len() as u64 >= m)
        .collect();
    if !rows.is_empty() && !marks.contains(&(rows.len() as u64)) {
        marks.push(rows.len() as u64);
    }
    for m in marks {
        let p = &curve[(m - 1) as usize];
        at.push(FiguresAt {
            iteration: m,
            success_last_200: p.success,
            greedy_success_last_200: p.greedy_success,
        });
    }
    TrainingFigures {
        iterations: rows.len(),
        held: rows.iter().filter(|r| r.held).count(),
        placed: rows.iter().filter(|r| r.placed).count(),
        explored: rows.iter().filter(|r| r.explored).count(),
        at,
        best_success_last_200: curve
            .iter()
            .skip(199)
            .map(|p| p.success)
            .fold(0.0, f64::max),
        success_last_1000: rate(tail(rows, 1000).iter()).unwrap_or(0.0),
        greedy_success_last_1000: rate(tail(rows, 1000).iter().filter(|r| !r.explored)),
        final_epsilon: rows.last().map_or(0.0, |r| r.epsilon),
    }
}

fn tail(rows: &[TrainingRow], n: usize) -> &[TrainingRow] {
    &rows[rows.len().saturating_sub(n)..]
}

/// Held / attempted over some rows; `None` without an attempt.
fn rate<'a>(rows: impl Iterator<Item = &'a TrainingRow>) -> Option<f64> {
    let (mut n, mut held) = (0usize, 0usize);
    for r in rows.filter(|r| r.attempted) {
        n += 1;
        held += usize::from(r.held);
    }
    (n > 0).then(|| held as f64 / n as f64)
}

/// The figures as a table for people.
pub fn format_figures(f: &TrainingFigures) -> String {
    let mut out = format!(
        "{} iterations: {} held, {} placed, {} explored; final ε {}\n| at iteration | success, last 200 attempts | greedy success, last 200 greedy attempts |\n|---:|---:|---:|\n",
        f.iterations, f.held, f.placed, f.explored, f.final_epsilon
    );
    for a in &f.at {
        out.push_str(&format!(
            "| {} | {:.1} % | {} |\n",
            a.iteration,
            100.0 * a.success_last_200,
            a.greedy_success_last_200
                .map_or("—".into(), |g| format!("{:.1} %", 100.0 * g))
        ));
    }
    out.push_str(&format!(
        "best 200-attempt window: {:.1} %; last 1,000 attempts: {:.1} % (greedy {})\n",
        100.0 * f.best_success_last_200,
        100.0 * f.success_last_1000,
        f.greedy_success_last_1000
            .map_or("—".into(), |g| format!("{:.1} %", 100.0 * g))
    ));
    out
}

/// Mean, spread and median of one figure over several training logs (seeds).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Spread {
    pub n: usize,
    pub mean: f64,
    pub median: f64,
    pub min: f64,
    pub max: f64,
    /// Sample standard deviation (0 for one log).
    pub sd: f64,
}

impl Spread {
    /// `None` for no values.
    pub fn of(values: &[f64]) -> Option<Spread> {
        if values.is_empty() {
            return None;
        }
        let n = values.len();
        let mut v = values.to_vec();
        v.sort_by(|a, b| a.total_cmp(b));
        let mean = v.iter().sum::<f64>() / n as f64;
        let median = match n % 2 {
            1 => v[n / 2],
            _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        };
        let var = match n {
            1 => 0.0,
            _ => v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64,
        };
        Some(Spread {
            n,
            mean,
            median,
            min: v[0],
            max: v[n - 1],
            sd: var.sqrt(),
        })
    }
}

/// The figures of several logs of one recipe (seeds) side by side, each figure's spread over
/// the logs that reach it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SeedSummary {
    pub logs: Vec<(String, TrainingFigures)>,
    /// Greedy success over the last 200 greedy attempts at 1,000 and at 3,000 iterations.
    pub greedy_last_200_at_1000: Option<Spread>,
    pub greedy_last_200_at_3000: Option<Spread>,
    pub success_last_200_at_3000: Option<Spread>,
    pub greedy_last_1000: Option<Spread>,
    pub success_last_1000: Option<Spread>,
}

pub fn seed_summary(logs: Vec<(String, TrainingFigures)>) -> SeedSummary {
    let at = |m: u64, greedy: bool| -> Vec<f64> {
        logs.iter()
            .filter_map(|(_, f)| {
                let a = f.at.iter().find(|a| a.iteration == m)?;
                match greedy {
                    true => a.greedy_success_last_200,
                    false => Some(a.success_last_200),
                }
            })
            .collect()
    };
    let greedy_1000: Vec<f64> = logs
        .iter()
        .filter_map(|(_, f)| f.greedy_success_last_1000)
        .collect();
    let all_1000: Vec<f64> = logs.iter().map(|(_, f)| f.success_last_1000).collect();
    SeedSummary {
        greedy_last_200_at_1000: Spread::of(&at(1000, true)),
        greedy_last_200_at_3000: Spread::of(&at(3000, true)),
        success_last_200_at_3000: Spread::of(&at(3000, false)),
        greedy_last_1000: Spread::of(&greedy_1000),
        success_last_1000: Spread::of(&all_1000),
        logs,
    }
}

/// The summary as a table for people: one row per log, then the spread of each column.
pub fn format_seed_summary(s: &SeedSummary) -> String {
    let pct = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{:.1} %", 100.0 * v));
    let at = |f: &TrainingFigures, m: u64| f.at.iter().find(|a| a.iteration == m).copied();
    let mut out = String::from(
        "| log | iterations | greedy, last 200 at 1,000 | greedy, last 200 at 3,000 | all, last 200 at 3,000 | greedy, last 1,000 | all, last 1,000 |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for (name, f) in &s.logs {
        out.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {} |\n",
            f.iterations,
            pct(at(f, 1000).and_then(|a| a.greedy_success_last_200)),
            pct(at(f, 3000).and_then(|a| a.greedy_success_last_200)),
            pct(at(f, 3000).map(|a| a.success_last_200)),
            pct(f.greedy_success_last_1000),
            pct(Some(f.success_last_1000)),
        ));
    }
    let spread = |v: &Option<Spread>| {
        v.map_or("—".to_string(), |v| {
            format!(
                "{:.1} ± {:.1} (median {:.1}, {:.1}–{:.1})",
                100.0 * v.mean,
                100.0 * v.sd,
                100.0 * v.median,
                100.0 * v.min,
                100.0 * v.max
            )
        })
    };
    out.push_str(&format!(
        "| mean ± sd over {} logs | | {} | {} | {} | {} | {} |\n",
        s.logs.len(),
        spread(&s.greedy_last_200_at_1000),
        spread(&s.greedy_last_200_at_3000),
        spread(&s.success_last_200_at_3000),
        spread(&s.greedy_last_1000),
        spread(&s.success_last_1000),
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(iteration: u64, held: bool, explored: bool, attempted: bool) -> TrainingRow {
        TrainingRow {
            iteration,
            epsilon: 0.1,
            explored,
            attempted,
            held,
            placed: held,
            reward: if held { 1.0 } else { 0.0 },
        }
    }

    #[test]
    fn rolling_success_is_scaled_before_the_window_fills_and_counts_invalid_actions() {
        let mut r = Rolling::new(4);
        r.push(&row(0, true, false, true));
        assert_eq!(r.success(), 0.25, "1 of 1 scaled by 1/4");
        // An unexecutable action is an attempt (attempted = 1, held = 0): a failure.
        r.push(&row(1, false, false, true));
        assert_eq!(r.attempts(), 2);
        for i in 0..2 {
            r.push(&row(2 + i, false, true, true));
        }
        assert_eq!(r.success(), 0.25);
        r.push(&row(4, true, false, true));
        assert_eq!(r.success(), 0.25, "the oldest success left the window");
        assert_eq!(r.greedy_rate(), Some(2.0 / 3.0));
    }

    #[test]
    fn seed_spread_has_the_median_and_sample_deviation_of_the_logs() {
        let log = |every: u64| -> Vec<TrainingRow> {
            (0..3000u64)
                .map(|i| row(i, i % every != 0, false, true))
                .collect()
        };
        // Success rates 1/2, 2/3 and 3/4 of attempts.
        let logs: Vec<(String, TrainingFigures)> = [2u64, 3, 4]
            .iter()
            .map(|&e| (format!("every{e}"), figures(&log(e))))
            .collect();
        let s = seed_summary(logs);
        let g = s.greedy_last_1000.unwrap();
        assert_eq!(g.n, 3);
        assert!((g.median - 2.0 / 3.0).abs() < 0.01, "{g:?}");
        assert!((g.min - 0.5).abs() < 0.01 && (g.max - 0.75).abs() < 0.01);
        let expected_sd = {
            let m = (0.5 + 2.0 / 3.0 + 0.75) / 3.0;
            (((0.5f64 - m).powi(2) + (2.0 / 3.0 - m).powi(2) + (0.75 - m).powi(2)) / 2.0).sqrt()
        };
        assert!((g.sd - expected_sd).abs() < 0.01, "{g:?}");
        assert_eq!(s.greedy_last_200_at_3000.unwrap().n, 3);
        let t = format_seed_summary(&s);
        assert!(
            t.contains("| every2 | 3000 |") && t.contains("mean ± sd over 3 logs"),
            "{t}"
        );
        // A log that stops before 3,000 iterations does not enter the 3,000 column.
        let short = figures(&log(2)[..1500]);
        let s = seed_summary(vec![
            ("short".into(), short),
            ("full".into(), figures(&log(2))),
        ]);
        assert_eq!(s.greedy_last_200_at_3000.unwrap().n, 1);
    }

    #[test]
    fn figures_at_1000_and_3000_come_from_the_rows() {
        // 3,000 iterations: the first 1,000 fail, then every other attempt holds.
        let rows: Vec<TrainingRow> = (0..3000u64)
            .map(|i| row(i, i >= 1000 && i % 2 == 0, i % 10 == 0, true))
            .collect();
        let f = figures(&rows);
        assert_eq!(f.iterations, 3000);
        assert_eq!(f.at.len(), 2);
        assert_eq!(f.at[0].iteration, 1000);
        assert_eq!(f.at[0].success_last_200, 0.0);
        assert_eq!(f.at[1].iteration, 3000);
        assert!((f.at[1].success_last_200 - 0.5).abs() < 1e-12);
        // Greedy rows: i % 10 != 0; among them the even ones hold: 4 of every 9.
        let g = f.at[1].greedy_success_last_200.unwrap();
        assert!((g - 4.0 / 9.0).abs() < 0.01, "{g}");
        assert!(format_figures(&f).contains("| 3000 | 50.0 % |"));
        assert!((f.success_last_1000 - 0.5).abs() < 1e-12);
        assert!((f.greedy_success_last_1000.unwrap() - 400.0 / 900.0).abs() < 1e-12);
    }
}
