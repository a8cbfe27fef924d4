//! `[realtime]`: how the two servo loops are scheduled: the controller's, and the simulator's
//! (which stands in for the robot's own clock when `clock.mode = "realtime"`).

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

/// CPUs a `cpu_set_t` can name.
pub const MAX_CPUS: usize = 1024;

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RealtimeConfig {
    /// The controller's main thread (the servo loop and the episode that feeds it).
    pub controller: ThreadSchedule,
    /// The simulator's main thread (servo ticks, camera, physics).
    pub sim: ThreadSchedule,
}

/// What a real-time robot stack asks of the OS for one thread. Each is refused by the OS
/// without the privilege (CAP_SYS_NICE, CAP_IPC_LOCK): the process then warns and runs on.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ThreadSchedule {
    /// `SCHED_FIFO` priority 1..=99 (ros2_control uses 50); 0 keeps normal scheduling.
    pub priority: u32,
    /// CPUs the thread may run on (empty: any).
    pub cpus: Vec<usize>,
    /// Lock the process's memory (`mlockall`): no page fault in the loop.
    pub lock_memory: bool,
}

impl ThreadSchedule {
    /// Nothing asked of the OS.
    pub fn is_default(&self) -> bool {
        self == &ThreadSchedule::default()
    }

    fn validate(&self, key: &str, v: &mut Validator) {
        v.require(
            self.priority <= 99,
            &format!("{key}.priority"),
            self.priority,
            "0 (normal scheduling) or a SCHED_FIFO priority 1..=99",
        );
        // A cpu_set_t holds 1024 CPUs; one this machine lacks is refused by the OS at start.
        if let Some(c) = self.cpus.iter().find(|&&c| c >= MAX_CPUS) {
            v.problem(&format!("{key}.cpus"), c, "CPU indices below 1024");
        }
    }
}

impl Section for RealtimeConfig {
    fn validate(&self, v: &mut Validator) {
        self.controller.validate("realtime.controller", v);
        self.sim.validate("realtime.sim", v);
    }
}
