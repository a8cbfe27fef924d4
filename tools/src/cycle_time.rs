//! Robot time per cycle from a transitions log: how long the arm moves per grasp-and-place and
//! per attempt, and objects placed per hour of robot time — the figures a cell is judged by.
//! Robot time is the servo ticks of every motion (failed grasps, recoveries and the way back
//! included); waiting for a frame or a proposal is not robot time in lockstep, and a
//! simulator reset moves no robot.

use serde::Serialize;

use ipc_types::messages::outcome;
use ipc_types::records::eval_result::RunResult;
use ipc_types::records::transition::TransitionRecord;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CycleTime {
    /// Transitions in the log (attempts, invalid actions included).
    pub transitions: usize,
    /// Objects placed in the bin (judged by the robot's own gripper state).
    pub placed: usize,
    /// Median and 90th percentile robot time of the iterations that placed an object (s).
    pub median_grasp_and_place_s: f64,
    pub p90_grasp_and_place_s: f64,
    /// Median robot time of every iteration (s).
    pub median_iteration_s: f64,
    /// All robot time over the log (s).
    pub robot_time_s: f64,
    /// Objects placed per hour of robot time.
    pub placed_per_robot_hour: f64,
    /// Median robot time of each phase (in the order the actions ran them) over the
    /// iterations that placed an object and logged their phases (s); empty for older logs.
    pub median_phase_s: Vec<(String, f64)>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// The figures of `records` (in log order).
pub fn cycle_time(records: &[TransitionRecord]) -> CycleTime {
    let mut placed: Vec<f64> = records
        .iter()
        .filter(|r| r.outcome & outcome::PLACED != 0)
        .map(|r| r.motion_time_s)
        .collect();
    let mut all: Vec<f64> = records.iter().map(|r| r.motion_time_s).collect();
    placed.sort_by(f64::total_cmp);
    all.sort_by(f64::total_cmp);
    let robot_time_s: f64 = all.iter().sum();
    let mut phases: Vec<(String, Vec<f64>)> = Vec::new();
    for r in records.iter().filter(|r| r.outcome & outcome::PLACED != 0) {
        for (name, s) in &r.phases_s {
            match phases.iter_mut().find(|(n, _)| n == name) {
                Some((_, v)) => v.push(*s),
                None => phases.push((name.clone(), vec![*s])),
            }
        }
    }
    let median_phase_s = phases
        .into_iter()
        .map(|(name, mut v)| {
            v.sort_by(f64::total_cmp);
            (name, percentile(&v, 0.5))
        })
        .collect();
    CycleTime {
        transitions: records.len(),
        placed: placed.len(),
        median_grasp_and_place_s: percentile(&placed, 0.5),
        p90_grasp_and_place_s: percentile(&placed, 0.9),
        median_iteration_s: percentile(&all, 0.5),
        robot_time_s,
        placed_per_robot_hour: placed.len() as f64 / (robot_time_s / 3600.0),
        median_phase_s,
    }
}

/// Robot time over evaluation runs (`qpick eval` results): each run's robot time from the
/// robot's own clock, so a suite cleared by two cycles or two policies compares directly.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EvalCycleTime {
    pub runs: usize,
    /// Objects placed (the robot's own judgement) and their attempts.
    pub placed: u64,
    pub attempts: u64,
    pub robot_time_s: f64,
    /// Robot time per placed object, failed attempts included (s).
    pub robot_time_per_placed_s: f64,
    pub placed_per_robot_hour: f64,
}

/// The figures of evaluation runs (runs that ended in an error are left out).
pub fn eval_cycle_time(runs: &[RunResult]) -> EvalCycleTime {
    let ok: Vec<&RunResult> = runs.iter().filter(|r| r.error.is_none()).collect();
    let placed: u64 = ok.iter().map(|r| r.places_ok).sum();
    let attempts: u64 = ok.iter().map(|r| r.attempts).sum();
    let robot_time_s: f64 = ok.iter().map(|r| r.sim_time_s).sum();
    EvalCycleTime {
        runs: ok.len(),
        placed,
        attempts,
        robot_time_s,
        robot_time_per_placed_s: robot_time_s / placed as f64,
        placed_per_robot_hour: placed as f64 / (robot_time_s / 3600.0),
    }
}

pub fn format_eval(c: &EvalCycleTime) -> String {
    format!(
        "runs {}  attempts {}  placed {}\n\
         robot time per placed object (failures included): {:.2} s\n\
         robot time in all: {:.0} s  →  {:.0} objects placed per robot hour\n",
        c.runs,
        c.attempts,
        c.placed,
        c.robot_time_per_placed_s,
        c.robot_time_s,
        c.placed_per_robot_hour
    )
}

pub fn format(c: &CycleTime) -> String {
    let mut out = format!(
        "transitions {}  placed {}\n\
         robot time per grasp-and-place: median {:.2} s, p90 {:.2} s\n\
         robot time per iteration (any outcome): median {:.2} s\n\
         robot time in all: {:.0} s  →  {:.0} objects placed per robot hour\n",
        c.transitions,
        c.placed,
        c.median_grasp_and_place_s,
        c.p90_grasp_and_place_s,
        c.median_iteration_s,
        c.robot_time_s,
        c.placed_per_robot_hour
    );
    if !c.median_phase_s.is_empty() {
        let each: Vec<String> = c
            .median_phase_s
            .iter()
            .map(|(name, s)| format!("{name} {s:.2}"))
            .collect();
        out += &format!(
            "per phase of a grasp-and-place, median (s): {}\n",
            each.join(" · ")
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(outcome: u32, motion_time_s: f64) -> TransitionRecord {
        TransitionRecord {
            iteration: 0,
            frame_id_s: 0,
            frame_id_s_next: 0,
            rotation_index: 0,
            row: 0,
            col: 0,
            reward: 0.0,
            predicted_q: 0.0,
            next_max_q: 0.0,
            epsilon: 0.0,
            outcome,
            flags: Vec::new(),
            target: None,
            motion_time_s,
            stamp_ns: 0,
            knocked_out_sim_truth: None,
            phases_s: Vec::new(),
            primitive: 0,
        }
    }

    #[test]
    fn failed_attempts_count_against_the_hourly_rate_but_not_the_cycle() {
        let p = outcome::HELD | outcome::PLACED;
        let log = [
            rec(p, 4.0),
            rec(p, 3.0),
            rec(0, 2.5),
            rec(p, 5.0),
            rec(0, 3.5),
        ];
        let c = cycle_time(&log);
        assert_eq!((c.transitions, c.placed), (5, 3));
        assert_eq!(c.median_grasp_and_place_s, 4.0);
        assert_eq!(c.p90_grasp_and_place_s, 5.0);
        assert_eq!(c.median_iteration_s, 3.5);
        assert_eq!(c.robot_time_s, 18.0);
        assert!((c.placed_per_robot_hour - 3.0 / 18.0 * 3600.0).abs() < 1e-9);
    }

    #[test]
    fn phases_are_the_medians_over_placed_iterations_in_the_order_they_ran() {
        let p = outcome::HELD | outcome::PLACED;
        let with = |outcome: u32, phases: &[(&str, f64)]| TransitionRecord {
            phases_s: phases.iter().map(|(n, s)| (n.to_string(), *s)).collect(),
            ..rec(outcome, 4.0)
        };
        let log = [
            with(p, &[("approach", 1.0), ("close", 0.2), ("release", 0.3)]),
            with(p, &[("approach", 2.0), ("close", 0.4), ("release", 0.3)]),
            with(p, &[("approach", 1.5), ("close", 0.3), ("release", 0.2)]),
            // A failed grasp's phases are not a grasp-and-place's.
            with(0, &[("approach", 9.0), ("close", 9.0)]),
        ];
        let c = cycle_time(&log);
        let names: Vec<&str> = c.median_phase_s.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["approach", "close", "release"]);
        assert_eq!(c.median_phase_s[0].1, 1.5);
        assert_eq!(c.median_phase_s[1].1, 0.3);
        assert_eq!(c.median_phase_s[2].1, 0.3);
        assert!(format(&c).contains("approach 1.50 · close 0.30 · release 0.30"));
        assert!(cycle_time(&[rec(p, 4.0)]).median_phase_s.is_empty());
    }

    #[test]
    fn eval_runs_count_every_attempt_and_leave_out_broken_runs() {
        let run = |placed: u64, attempts: u64, t: f64, error: Option<&str>| RunResult {
            places_ok: placed,
            attempts,
            sim_time_s: t,
            error: error.map(str::to_string),
            ..RunResult::empty("s.toml", "s", 0, "model")
        };
        let c = eval_cycle_time(&[
            run(3, 4, 12.0, None),
            run(1, 3, 8.0, None),
            run(9, 9, 1.0, Some("broken")),
        ]);
        assert_eq!((c.runs, c.placed, c.attempts), (2, 4, 7));
        assert_eq!(c.robot_time_per_placed_s, 5.0);
        assert!((c.placed_per_robot_hour - 720.0).abs() < 1e-9);
    }
}
