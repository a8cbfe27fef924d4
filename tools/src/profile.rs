//! `qpick profile`: attaches to a running deployment as a passive subscriber and reports the
//! latency of every pipeline stage and of the servo loop, from the stamps the messages carry.
//! Histograms are fixed-size HDR histograms: recording never allocates.

use ipc_types::Receive;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::taps::Taps;
use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use iceoryx2::prelude::{CallbackProgression, ZeroCopySend};
use ipc_types::messages::{RobotState, StageStamps};
use ipc_types::transport::{Bus, SliceInbox};
use serde::Serialize;

/// Latency histogram in nanoseconds, 1 µs to 1 h at 3 significant digits.
struct Hist {
    h: Histogram<u64>,
}

impl Hist {
    fn new() -> Result<Hist> {
        Ok(Hist {
            h: Histogram::new_with_bounds(1_000, 3_600_000_000_000, 3)
                .context("histogram bounds")?,
        })
    }

    fn record(&mut self, ns: u64) {
        self.h.saturating_record(ns.max(1_000));
    }

    fn summary(&self, name: &str, dropped: u64, late: u64) -> StageReport {
        let ms = |ns: u64| ns as f64 / 1e6;
        let count = self.h.len();
        let q = |p: f64| {
            if count == 0 {
                0.0
            } else {
                ms(self.h.value_at_quantile(p))
            }
        };
        StageReport {
            stage: name.to_string(),
            count,
            p50_ms: q(0.5),
            p90_ms: q(0.9),
            p99_ms: q(0.99),
            max_ms: if count == 0 { 0.0 } else { ms(self.h.max()) },
            dropped,
            late,
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageReport {
    pub stage: String,
    pub count: u64,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Upstream messages that never reached this stage during the window (or that the
    /// profiler itself missed: gaps in the sequence it observed).
    pub dropped: u64,
    /// Servo ticks without a fresh command in time (servo rows only).
    pub late: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ProfileReport {
    pub prefix: String,
    pub duration_s: f64,
    pub stages: Vec<StageReport>,
    pub servo: Vec<StageReport>,
}

/// The pipeline stages, in order: (name, from stamp, to stamp).
pub type StampOf = fn(&StageStamps) -> u64;

pub const STAGES: [(&str, StampOf, StampOf); 6] = [
    (
        "capture_to_frame_published",
        |s| s.capture_ns,
        |s| s.frame_published_ns,
    ),
    (
        "frame_to_heightmap",
        |s| s.frame_published_ns,
        |s| s.heightmap_published_ns,
    ),
    (
        "heightmap_to_qmaps",
        |s| s.heightmap_published_ns,
        |s| s.qmaps_published_ns,
    ),
    (
        "qmaps_to_proposal_received",
        |s| s.qmaps_published_ns,
        |s| s.proposal_received_ns,
    ),
    (
        "proposal_to_first_setpoint",
        |s| s.proposal_received_ns,
        |s| s.first_setpoint_ns,
    ),
    (
        "capture_to_first_setpoint",
        |s| s.capture_ns,
        |s| s.first_setpoint_ns,
    ),
];

/// Recent frames' stamps, for the Chrome-trace export.
const TRACE_FRAMES: usize = 64;

/// Records the latency of stage `stage` (an index into [`STAGES`]) of every message waiting in
/// `inbox`, and when its frame (`stamps_and_frame` gives both) passed the stage.
fn drain_stage<H: std::fmt::Debug + Copy + Default + ZeroCopySend + 'static>(
    inbox: &SliceInbox<H>,
    stage: usize,
    stamps_and_frame: impl Fn(&H) -> (StageStamps, u64),
    hists: &mut [Hist],
    seen: &mut [HashMap<u64, Instant>],
) -> Result<()> {
    let (_, from, to) = STAGES[stage];
    inbox.drain_events();
    while let Some(s) = inbox.receive()? {
        let (stamps, frame) = stamps_and_frame(s.user_header());
        hists[stage].record(to(&stamps).saturating_sub(from(&stamps)));
        seen[stage].insert(frame, Instant::now());
    }
    Ok(())
}

/// Ticks of history the deadline check keeps (4 s at 1 kHz).
const DEADLINE_WINDOW_TICKS: u64 = 4096;

/// Servo commands that missed their tick, judged from both sides of the link: the command
/// for tick T was on time when the robot's state of tick T says it applied it
/// (`applied_command_tick == T`); a late one is applied a tick later, or never. Ticks in which
/// the controller sends nothing (at rest between motions) are not judged.
struct DeadlineCheck {
    /// Commanded ticks whose state has not been seen yet, with the command's send stamp.
    commanded: BTreeMap<u64, u64>,
    /// Recent states: tick → (whether that tick's own command was applied, state stamp).
    applied: BTreeMap<u64, (bool, u64)>,
    on_time: u64,
    late: u64,
    /// The controller's reaction: state of tick T − 1 published → command for T sent.
    reaction: Hist,
}

impl std::fmt::Debug for DeadlineCheck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeadlineCheck")
            .field("commanded", &self.commanded)
            .field("applied", &self.applied)
            .field("on_time", &self.on_time)
            .field("late", &self.late)
            .finish()
    }
}

impl DeadlineCheck {
    fn new() -> Result<Self> {
        Ok(Self {
            commanded: BTreeMap::new(),
            applied: BTreeMap::new(),
            on_time: 0,
            late: 0,
            reaction: Hist::new()?,
        })
    }

    fn command(&mut self, tick: u64, stamp_ns: u64) {
        self.commanded.insert(tick, stamp_ns);
        self.settle();
    }

    fn state(&mut self, st: &RobotState) {
        self.applied
            .insert(st.tick, (st.applied_command_tick == st.tick, st.stamp_ns));
        self.settle();
    }

    fn settle(&mut self) {
        let applied = &self.applied;
        let (mut on_time, mut late) = (0, 0);
        let reaction = &mut self.reaction;
        self.commanded.retain(|t, sent_ns| match applied.get(t) {
            Some(&(ok, _)) => {
                if ok {
                    on_time += 1;
                } else {
                    late += 1;
                }
                if let Some(&(_, prev_ns)) = t.checked_sub(1).and_then(|p| applied.get(&p)) {
                    reaction.record(sent_ns.saturating_sub(prev_ns));
                }
                false
            }
            None => true,
        });
        self.on_time += on_time;
        self.late += late;
        // Bounded memory: forget states (and commands whose state the profiler missed) that
        // fell out of the window, oldest first (a split_off per message moved the whole
        // window every time).
        if let Some(&newest) = self.applied.keys().next_back() {
            let oldest = newest.saturating_sub(DEADLINE_WINDOW_TICKS);
            while self
                .applied
                .first_key_value()
                .is_some_and(|(&t, _)| t < oldest)
            {
                self.applied.pop_first();
            }
            while self
                .commanded
                .first_key_value()
                .is_some_and(|(&t, _)| t < oldest)
            {
                self.commanded.pop_first();
            }
        }
    }

    /// The late-command row (count: commands judged) and the controller's reaction row.
    fn summary(&self) -> [StageReport; 2] {
        let late = StageReport {
            stage: "servo_commands_late".into(),
            count: self.on_time + self.late,
            p50_ms: 0.0,
            p90_ms: 0.0,
            p99_ms: 0.0,
            max_ms: 0.0,
            dropped: 0,
            late: self.late,
        };
        [late, self.reaction.summary("servo_state_to_command", 0, 0)]
    }
}

/// Attaches to `prefix` for `duration` and reports. `trace` receives a Chrome trace
/// (chrome://tracing, Perfetto) of the most recent frames.
pub fn profile(prefix: &str, duration: Duration, trace: Option<&Path>) -> Result<ProfileReport> {
    let bus = Bus::open(prefix, "profiler")?;
    let taps = Taps::open(&bus)?;
    let Taps {
        frames,
        heightmaps,
        proposals,
        commands,
        states,
        ..
    } = &taps;

    let mut stage_hists: Vec<Hist> = STAGES.iter().map(|_| Hist::new()).collect::<Result<_>>()?;
    let mut tick_period = Hist::new()?;
    let mut cmd_to_state = Hist::new()?;
    let mut jitter = Hist::new()?;
    let mut publish_jitter = Hist::new()?;
    let mut deadlines = DeadlineCheck::new()?;
    let mut servo_dropped = 0u64;
    let mut late_first: Option<u32> = None;
    let mut late_last = 0u32;

    // Frame ids seen per stage (bounded), for drop counting.
    let mut seen: [HashMap<u64, Instant>; 4] = Default::default();
    let mut recent: VecDeque<(u64, StageStamps)> = VecDeque::with_capacity(TRACE_FRAMES);
    let mut last_state: Option<RobotState> = None;
    let mut nominal_period_ns = 0u64;
    let mut first_setpoint_done: HashMap<u64, ()> = HashMap::new();

    let waitset = bus.waitset()?;
    let guards = taps.attach(&waitset)?;
    let _tick = waitset.attach_interval(Duration::from_millis(100))?;
    let start = Instant::now();
    let mut error: Option<anyhow::Error> = None;
    let mut interrupted = false;
    while start.elapsed() < duration && error.is_none() && !interrupted {
        let run = waitset.wait_and_process_once_with_timeout(
            |_| CallbackProgression::Continue,
            Duration::from_millis(100),
        )?;
        use iceoryx2::waitset::WaitSetRunResult;
        interrupted = matches!(
            run,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        );
        let _ = &guards;
        let mut step = || -> Result<()> {
            // Taps the profiler does not read still wake the wait set: reset them, or the
            // loop spins (measured: 69 % of a core, and inference 2× slower beside it).
            taps.transitions.drain_events();
            taps.sim.drain_events();
            let (hists, seen) = (&mut stage_hists, &mut seen);
            drain_stage(frames, 0, |h| (h.stamps, h.frame_id), hists, seen)?;
            drain_stage(
                heightmaps,
                1,
                |h| (h.stamps, h.source_frame_id),
                hists,
                seen,
            )?;
            drain_stage(proposals, 2, |h| (h.stamps, h.source_frame_id), hists, seen)?;
            commands.drain_events();
            while let Some(c) = commands.receive()? {
                deadlines.command(c.tick, c.stamp_ns);
                if c.source_frame_id != 0
                    && c.stamps.first_setpoint_ns != 0
                    && first_setpoint_done.insert(c.source_frame_id, ()).is_none()
                {
                    let s = c.stamps;
                    for (i, (_, from, to)) in STAGES.iter().enumerate().skip(3) {
                        stage_hists[i].record(to(&s).saturating_sub(from(&s)));
                    }
                    seen[3].insert(c.source_frame_id, Instant::now());
                    if recent.len() == TRACE_FRAMES {
                        recent.pop_front();
                    }
                    recent.push_back((c.source_frame_id, s));
                }
            }
            states.drain_events();
            while let Some(st) = states.receive()? {
                deadlines.state(&st);
                if st.servo_period_ns > 0 {
                    nominal_period_ns = st.servo_period_ns;
                }
                late_first.get_or_insert(st.late_commands);
                late_last = st.late_commands;
                if let Some(prev) = last_state {
                    if st.tick == prev.tick + 1 {
                        // The robot's clock: when each tick started (where the robot reports
                        // it), else when its state was published.
                        let started = |s: &RobotState| {
                            if s.tick_started_ns > 0 {
                                s.tick_started_ns
                            } else {
                                s.stamp_ns
                            }
                        };
                        let dt = started(&st).saturating_sub(started(&prev));
                        let published = st.stamp_ns.saturating_sub(prev.stamp_ns);
                        tick_period.record(dt);
                        if nominal_period_ns > 0 {
                            jitter.record(dt.abs_diff(nominal_period_ns));
                            publish_jitter.record(published.abs_diff(nominal_period_ns));
                        }
                    } else if st.tick > prev.tick + 1 {
                        servo_dropped += st.tick - prev.tick - 1;
                    }
                }
                // Only a tick that applied its own command (in realtime, ticks at rest apply
                // none and keep the last one's stamp).
                if st.applied_command_stamp_ns != 0
                    && st.applied_command_tick == st.tick
                    && st.tick != last_state.map_or(u64::MAX, |p| p.tick)
                {
                    cmd_to_state.record(st.stamp_ns.saturating_sub(st.applied_command_stamp_ns));
                }
                last_state = Some(st);
            }
            Ok(())
        };
        if let Err(e) = step() {
            error = Some(e);
        }
    }
    if let Some(e) = error {
        return Err(e);
    }

    // A message counts as dropped by a stage when its upstream saw it more than 2 s before the
    // end and the stage never did.
    let settle = Duration::from_secs(2);
    let dropped_between = |up: &HashMap<u64, Instant>, down: &HashMap<u64, Instant>| {
        up.iter()
            .filter(|(id, t)| t.elapsed() > settle && !down.contains_key(id))
            .count() as u64
    };
    let drops = [
        0,
        dropped_between(&seen[0], &seen[1]),
        dropped_between(&seen[1], &seen[2]),
        0,
        0,
        0,
    ];
    let stages = STAGES
        .iter()
        .enumerate()
        .map(|(i, (name, _, _))| stage_hists[i].summary(name, drops[i], 0))
        .collect();
    let late = late_last.saturating_sub(late_first.unwrap_or(late_last)) as u64;
    let mut servo = vec![
        tick_period.summary("servo_tick_period", servo_dropped, late),
        jitter.summary("servo_tick_jitter", 0, 0),
        publish_jitter.summary("servo_state_publish_jitter", 0, 0),
        cmd_to_state.summary("servo_command_to_state", 0, late),
    ];
    servo.extend(deadlines.summary());
    if let Some(path) = trace {
        write_chrome_trace(path, &recent)?;
    }
    Ok(ProfileReport {
        prefix: prefix.to_string(),
        duration_s: start.elapsed().as_secs_f64(),
        stages,
        servo,
    })
}

/// Chrome trace-event JSON: one complete event per stage per frame, one track per stage.
fn write_chrome_trace(path: &Path, frames: &VecDeque<(u64, StageStamps)>) -> Result<()> {
    #[derive(Serialize)]
    struct Event<'a> {
        name: &'a str,
        cat: &'a str,
        ph: &'a str,
        ts: f64,
        dur: f64,
        pid: u32,
        tid: usize,
        args: serde_json::Value,
    }
    let mut events = Vec::new();
    for (frame_id, s) in frames {
        for (tid, (name, from, to)) in STAGES.iter().enumerate().take(5) {
            let (a, b) = (from(s), to(s));
            if a == 0 || b < a {
                continue;
            }
            events.push(Event {
                name,
                cat: "stage",
                ph: "X",
                ts: a as f64 / 1e3,
                dur: (b - a) as f64 / 1e3,
                pid: 1,
                tid,
                args: serde_json::json!({ "frame_id": frame_id }),
            });
        }
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    serde_json::to_writer(file, &serde_json::json!({ "traceEvents": events }))?;
    Ok(())
}

pub fn format_report(r: &ProfileReport) -> String {
    let mut out = format!(
        "qpick profile of {:?} over {:.1} s\n| {:<30} | {:>7} | {:>9} | {:>9} | {:>9} | {:>9} | {:>7} | {:>6} |\n",
        r.prefix, r.duration_s, "stage", "count", "p50 ms", "p90 ms", "p99 ms", "max ms", "dropped", "late"
    );
    out.push_str(&format!("|{}|\n", "-".repeat(112)));
    for s in r.stages.iter().chain(&r.servo) {
        out.push_str(&format!(
            "| {:<30} | {:>7} | {:>9.3} | {:>9.3} | {:>9.3} | {:>9.3} | {:>7} | {:>6} |\n",
            s.stage, s.count, s.p50_ms, s.p90_ms, s.p99_ms, s.max_ms, s.dropped, s.late
        ));
    }
    out
}

pub fn write_csv(r: &ProfileReport, path: &Path) -> Result<()> {
    let mut f =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    writeln!(f, "stage,count,p50_ms,p90_ms,p99_ms,max_ms,dropped,late")?;
    for s in r.stages.iter().chain(&r.servo) {
        writeln!(
            f,
            "{},{},{},{},{},{},{},{}",
            s.stage, s.count, s.p50_ms, s.p90_ms, s.p99_ms, s.max_ms, s.dropped, s.late
        )?;
    }
    Ok(())
}

/// Parses durations such as `60s`, `500ms`, `2m`, or plain seconds.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let (num, scale) = if let Some(v) = t.strip_suffix("ms") {
        (v, 1e-3)
    } else if let Some(v) = t.strip_suffix('s') {
        (v, 1.0)
    } else if let Some(v) = t.strip_suffix('m') {
        (v, 60.0)
    } else {
        (t, 1.0)
    };
    let value: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a duration: expected e.g. 60s, 500ms or 2m"))?;
    if !(value.is_finite() && value > 0.0) {
        return Err(format!("{text:?}: a duration must be > 0"));
    }
    Ok(Duration::from_secs_f64(value * scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_units_and_reject_garbage() {
        assert_eq!(parse_duration("60s").unwrap(), Duration::from_secs(60));
        assert_eq!(parse_duration("250ms").unwrap(), Duration::from_millis(250));
        assert_eq!(parse_duration("2m").unwrap(), Duration::from_secs(120));
        assert_eq!(parse_duration("3").unwrap(), Duration::from_secs(3));
        assert!(parse_duration("soon").is_err());
        assert!(parse_duration("-1s").is_err());
    }

    #[test]
    fn histogram_summary_reports_percentiles_in_ms() {
        let mut h = Hist::new().unwrap();
        for i in 1..=100u64 {
            h.record(i * 1_000_000);
        }
        let s = h.summary("x", 2, 1);
        assert_eq!(s.count, 100);
        assert!((s.p50_ms - 50.0).abs() < 0.2, "{s:?}");
        assert!((s.p99_ms - 99.0).abs() < 0.2, "{s:?}");
        assert!((s.max_ms - 100.0).abs() < 0.2, "{s:?}");
        assert_eq!((s.dropped, s.late), (2, 1));
    }

    /// A state of `tick` at `tick` ms that applied the command of tick `applied`.
    fn state(tick: u64, applied: u64) -> RobotState {
        RobotState {
            tick,
            stamp_ns: tick * 1_000_000,
            applied_command_tick: applied,
            ..Default::default()
        }
    }

    /// A command for `tick` sent 300 µs after the state before it.
    fn command(d: &mut DeadlineCheck, tick: u64) {
        d.command(tick, (tick - 1) * 1_000_000 + 300_000);
    }

    #[test]
    fn a_command_applied_a_tick_late_is_late_whichever_arrives_first() {
        let mut d = DeadlineCheck::new().unwrap();
        // Tick 10 on time (command seen before the state), 11 late (applied at 12 instead),
        // 12's command seen only after its state (the profiler's order), on time.
        d.state(&state(9, 9));
        command(&mut d, 10);
        d.state(&state(10, 10));
        command(&mut d, 11);
        d.state(&state(11, 10));
        d.state(&state(12, 12));
        command(&mut d, 12);
        // At rest: states without commands are not judged.
        d.state(&state(13, 12));
        d.state(&state(14, 12));
        let [s, reaction] = d.summary();
        assert_eq!((s.count, s.late), (3, 1), "{d:?}");
        assert_eq!(reaction.count, 3);
        assert!((reaction.p50_ms - 0.3).abs() < 0.01, "{reaction:?}");
    }

    #[test]
    fn the_deadline_window_stays_bounded() {
        let mut d = DeadlineCheck::new().unwrap();
        for t in 0..3 * DEADLINE_WINDOW_TICKS {
            d.state(&state(t, 0));
        }
        command(&mut d, 1); // its state fell out of the window: never judged, not kept
        assert!(d.applied.len() as u64 <= DEADLINE_WINDOW_TICKS + 1);
        assert!(d.commanded.is_empty());
    }
}
