//! The stage runner: the one loop every qpick process runs. It owns the heartbeat, readiness,
//! stop (SIGINT/SIGTERM or a caller's flag), the injected delays and hangs of fault tests,
//! and fatal errors; a process declares its inputs with their handlers, and its periodic
//! ticks, and keeps only the handlers.
//!
//! ```text
//! let runner = StageRunner::start(&bus, &config, ProcessKind::Perception)?; // beats STARTING
//! let frames = bus.slice_inbox(&services::CAMERA_FRAME)?;                    // ports
//! runner.serve(&mut node, Inputs::new().on(&frames, |node, cx| ...), &stop)  // READY
//! ```
//!
//! Priority is the declaration order: when several inputs woke the loop together, the first
//! declared is handled first, and between-messages work ([`Inputs::between_messages`], the
//! learner's training) runs only after every input has been served, polling all inputs again
//! after each unit of work.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::config::Config;
use crate::messages::ProcessKind;
use crate::transport::{Bus, HeartbeatHandle, Receive, Svc, TransportError};

/// Longest a stage sleeps without looking at its stop flag.
pub const STOP_POLL: Duration = Duration::from_millis(50);

type Handler<'a, S> = Box<dyn FnMut(&mut S, &StageRunner<'_>) -> anyhow::Result<()> + 'a>;
type Work<'a, S> = Box<dyn FnMut(&mut S, &StageRunner<'_>) -> anyhow::Result<bool> + 'a>;

/// What a stage reacts to, in priority order, each with its handler over the stage state `S`.
pub struct Inputs<'a, S> {
    messages: Vec<(&'a Listener<Svc>, Handler<'a, S>)>,
    ticks: Vec<(Duration, Handler<'a, S>)>,
    between: Option<Work<'a, S>>,
}

impl<S> Default for Inputs<'_, S> {
    fn default() -> Self {
        Self {
            messages: Vec::new(),
            ticks: Vec::new(),
            between: None,
        }
    }
}

impl<'a, S> Inputs<'a, S> {
    pub fn new() -> Self {
        Self::default()
    }

    /// Calls `handler` when `inbox` may hold messages; the handler receives until empty.
    pub fn on(
        mut self,
        inbox: &'a impl Receive,
        handler: impl FnMut(&mut S, &StageRunner<'_>) -> anyhow::Result<()> + 'a,
    ) -> Self {
        self.messages.push((inbox.listener(), Box::new(handler)));
        self
    }

    /// Calls `handler` every `period` of the monotonic clock, on absolute deadlines (a tick
    /// that cannot be kept is skipped, not bunched up).
    pub fn every(
        mut self,
        period: Duration,
        handler: impl FnMut(&mut S, &StageRunner<'_>) -> anyhow::Result<()> + 'a,
    ) -> Self {
        self.ticks.push((period, Box::new(handler)));
        self
    }

    /// Work done while no message waits, one unit per call; returns whether more is left.
    /// Every input is polled between two units, so messages keep their priority over it.
    pub fn between_messages(
        mut self,
        work: impl FnMut(&mut S, &StageRunner<'_>) -> anyhow::Result<bool> + 'a,
    ) -> Self {
        self.between = Some(Box::new(work));
        self
    }
}

/// One process's life on the bus: heartbeat from [`StageRunner::start`], ready when its
/// loop starts, stopped by a signal or the caller's flag.
pub struct StageRunner<'b> {
    bus: &'b Bus,
    kind: ProcessKind,
    heartbeat: HeartbeatHandle,
    injected_delay: Duration,
    stall_limit: Duration,
    injected_hang: Option<Duration>,
}

impl<'b> StageRunner<'b> {
    /// Starts the heartbeat (state STARTING): the supervisor sees the process alive while it
    /// builds its state (the network, the physics world), before it is ready.
    pub fn start(bus: &'b Bus, config: &Config, kind: ProcessKind) -> Result<Self, TransportError> {
        let heartbeat = bus.start_heartbeat(
            kind,
            Duration::from_millis(config.supervisor.heartbeat_period_ms),
        )?;
        Ok(Self {
            bus,
            kind,
            heartbeat,
            injected_delay: config.injected_delay(kind.name()),
            stall_limit: config.main_loop_stall_limit(),
            injected_hang: config.injected_hang(kind.name()),
        })
    }

    pub fn bus(&self) -> &'b Bus {
        self.bus
    }

    /// Counts one handled message in the heartbeat (frames, heightmaps, ticks, ...).
    pub fn count_handled(&self) {
        self.heartbeat.count_handled();
    }

    /// The main loop is alive (long handlers call it between units of work).
    pub fn progress(&self) {
        self.heartbeat.progress();
    }

    /// Sleeps for the fault tests' `testing.delay_ms` of this stage, if any (call where the
    /// stage's real work would take that long: before publishing its result).
    pub fn apply_injected_delay(&self) {
        if !self.injected_delay.is_zero() {
            std::thread::sleep(self.injected_delay);
        }
    }

    fn ready(&self) {
        self.heartbeat.set_ready();
        self.heartbeat
            .watch_main_loop(self.stall_limit, self.injected_hang);
        tracing::info!(
            process = self.kind.name(),
            prefix = self.bus.prefix(),
            "ready"
        );
    }

    /// Reports ready and runs `task`, a stage whose work is one long procedure that waits
    /// on its own (the controller's episode): its waits ask [`Bus::termination_requested`],
    /// which counts as the loop's progress.
    pub fn run_task<T>(&self, task: impl FnOnce(&Self) -> anyhow::Result<T>) -> anyhow::Result<T> {
        self.ready();
        task(self)
    }

    /// Reports ready and dispatches `inputs` until SIGINT/SIGTERM or `stop` (seen within
    /// [`STOP_POLL`]). A handler's error is fatal: the loop ends and returns it.
    pub fn serve<S>(
        &self,
        state: &mut S,
        mut inputs: Inputs<'_, S>,
        stop: &AtomicBool,
    ) -> anyhow::Result<()> {
        let ws = self.bus.waitset()?;
        let attach_failed = |e| anyhow::anyhow!("{}: waitset attach: {e:?}", self.kind.name());
        let message_guards = (inputs.messages.iter())
            .map(|(listener, _)| ws.attach_notification(*listener))
            .collect::<Result<Vec<_>, _>>()
            .map_err(attach_failed)?;
        // Wakes the loop to look at its stop flag (and keeps a WaitSet without inputs valid).
        let _stop_poll = ws.attach_interval(STOP_POLL).map_err(attach_failed)?;
        let mut woke_messages = vec![false; message_guards.len()];
        let mut deadlines = Deadlines::new(inputs.ticks.iter().map(|(period, _)| *period));
        self.ready();
        let stopping = || stop.load(Ordering::Relaxed);
        while !stopping() {
            woke_messages.fill(false);
            let wait = deadlines.wait_before_next();
            let at_tick = wait.is_zero();
            if at_tick {
                // At a tick: sleep to its deadline exactly and run the tick first; what
                // arrived meanwhile is served after it (a render or a reset requested during
                // the sleep would otherwise make the tick late: the robot's clock does not
                // wait). A tick handler that needs the newest message reads its inbox.
                deadlines.sleep_to_next();
                run_due_ticks(&mut deadlines, &mut inputs.ticks, state, self)?;
                woke_messages.fill(true);
            } else {
                let run = ws
                    .wait_and_process_once_with_timeout(
                        |id| {
                            for (woke, guard) in woke_messages.iter_mut().zip(&message_guards) {
                                *woke |= id.has_event_from(guard);
                            }
                            CallbackProgression::Continue
                        },
                        wait,
                    )
                    .map_err(|e| anyhow::anyhow!("{}: waitset: {e:?}", self.kind.name()))?;
                if matches!(
                    run,
                    WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
                ) {
                    break;
                }
            }
            self.progress();
            if stopping() {
                break;
            }
            for (woke, (listener, handler)) in woke_messages.iter().zip(&mut inputs.messages) {
                if *woke {
                    let _ = listener.try_wait(|_| {});
                    handler(state, self)?;
                }
            }
            if !at_tick {
                run_due_ticks(&mut deadlines, &mut inputs.ticks, state, self)?;
            }
            if let Some(work) = &mut inputs.between {
                while !stopping() && work(state, self)? {
                    self.progress();
                    for (_, handler) in &mut inputs.messages {
                        handler(state, self)?;
                    }
                }
            }
        }
        tracing::info!(process = self.kind.name(), "stopping");
        Ok(())
    }
}

/// Runs the handler of every tick that is due now, in declaration order.
fn run_due_ticks<S>(
    deadlines: &mut Deadlines,
    ticks: &mut [(Duration, Handler<'_, S>)],
    state: &mut S,
    runner: &StageRunner<'_>,
) -> anyhow::Result<()> {
    for (due, (_, handler)) in deadlines.take_due().zip(ticks) {
        if due {
            handler(state, runner)?;
        }
    }
    Ok(())
}

/// The WaitSet's timeouts have millisecond resolution (epoll): a tick is waited for by the
/// WaitSet until this close to its deadline, then slept for exactly.
const PRECISE_SLEEP: Duration = Duration::from_millis(2);

/// The next deadline of each periodic tick.
struct Deadlines {
    periods: Vec<Duration>,
    next: Vec<Instant>,
    due: Vec<bool>,
}

impl Deadlines {
    fn new(periods: impl Iterator<Item = Duration>) -> Self {
        let now = Instant::now();
        let periods: Vec<Duration> = periods.collect();
        Self {
            next: periods.iter().map(|p| now + *p).collect(),
            due: vec![false; periods.len()],
            periods,
        }
    }

    fn earliest(&self) -> Option<Instant> {
        self.next.iter().min().copied()
    }

    /// How long the WaitSet may wait now: up to [`PRECISE_SLEEP`] before the next tick, and
    /// never longer than [`STOP_POLL`]; zero when the next tick is that close.
    fn wait_before_next(&self) -> Duration {
        match self.earliest() {
            Some(t) => t
                .saturating_duration_since(Instant::now())
                .saturating_sub(PRECISE_SLEEP)
                .min(STOP_POLL),
            None => STOP_POLL,
        }
    }

    fn sleep_to_next(&self) {
        if let Some(t) = self.earliest() {
            let left = t.saturating_duration_since(Instant::now());
            if !left.is_zero() {
                std::thread::sleep(left);
            }
        }
    }

    /// Which ticks are due now (in declaration order); each due one moves to its next deadline
    /// after now, skipping any it missed.
    fn take_due(&mut self) -> impl Iterator<Item = bool> + '_ {
        let now = Instant::now();
        for ((next, period), due) in self.next.iter_mut().zip(&self.periods).zip(&mut self.due) {
            *due = *next <= now;
            while *next <= now {
                *next += *period;
            }
        }
        self.due.iter().copied()
    }
}

/// Opens the bus of a process binary on the config's prefix, clearing what dead processes of
/// the deployment left behind.
pub fn open_process_bus(config: &Config, kind: ProcessKind) -> Result<Bus, TransportError> {
    let bus = Bus::open(&config.deployment.prefix, kind.name())?;
    bus.cleanup_dead_nodes();
    Ok(bus)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::CameraTrigger;
    use crate::services;

    #[derive(Default)]
    struct Seen {
        order: Vec<&'static str>,
        ticks: u32,
        work_left: u32,
    }

    #[test]
    fn inputs_run_in_declared_order_ticks_fire_and_work_yields_to_messages() {
        let prefix = format!("utstage{}", std::process::id());
        let bus = Bus::open(&prefix, "unit-test").unwrap();
        let config = Config::default();
        let runner = StageRunner::start(&bus, &config, ProcessKind::Perception).unwrap();
        // Two topics of one type stand for a high- and a low-priority input.
        let high = bus.inbox(&services::CAMERA_TRIGGER).unwrap();
        let low = bus.inbox(&services::ROBOT_REQUEST).unwrap();
        let high_out = bus.outbox(&services::CAMERA_TRIGGER).unwrap();
        let low_out = bus.outbox(&services::ROBOT_REQUEST).unwrap();
        low_out.send(Default::default()).unwrap();
        high_out
            .send(CameraTrigger {
                trigger_id: 1,
                stamp_ns: 0,
            })
            .unwrap();
        let stop = AtomicBool::new(false);
        let mut seen = Seen {
            work_left: 3,
            ..Default::default()
        };
        let inputs = Inputs::new()
            .on(&high, |s: &mut Seen, _| {
                while high.receive()?.is_some() {
                    s.order.push("high");
                }
                Ok(())
            })
            .on(&low, |s: &mut Seen, _| {
                while low.receive()?.is_some() {
                    s.order.push("low");
                }
                Ok(())
            })
            .every(Duration::from_millis(10), |s: &mut Seen, _| {
                s.ticks += 1;
                if s.ticks >= 5 {
                    stop.store(true, Ordering::Relaxed);
                }
                Ok(())
            })
            .between_messages(|s: &mut Seen, _| {
                if s.work_left == 0 {
                    return Ok(false);
                }
                s.work_left -= 1;
                s.order.push("work");
                if s.work_left == 2 {
                    // A message arriving during work is served before the next unit.
                    high_out.send(Default::default())?;
                }
                Ok(true)
            });
        runner.serve(&mut seen, inputs, &stop).unwrap();
        assert_eq!(seen.order[..2], ["high", "low"], "{:?}", seen.order);
        assert_eq!(
            seen.order[2..],
            ["work", "high", "work", "work"],
            "{:?}",
            seen.order
        );
        assert!(seen.ticks >= 5);
    }

    #[test]
    fn a_handler_error_ends_the_loop_and_is_returned() {
        let prefix = format!("utstagee{}", std::process::id());
        let bus = Bus::open(&prefix, "unit-test").unwrap();
        let runner = StageRunner::start(&bus, &Config::default(), ProcessKind::Inference).unwrap();
        let stop = AtomicBool::new(false);
        let inputs = Inputs::new().every(Duration::from_millis(5), |_: &mut (), _| {
            anyhow::bail!("handler failed on purpose")
        });
        let e = runner.serve(&mut (), inputs, &stop).unwrap_err();
        assert!(e.to_string().contains("on purpose"), "{e}");
    }
}
