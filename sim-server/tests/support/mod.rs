//! An in-process sim-server on a thread and the client side of its services, shared by the
//! IPC test and the lockstep bench (which includes this file by path).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use ipc_types::transport::{Inbox, Receive};
use ipc_types::{Config, RobotState};
use sim_server::ServeStats;

/// `sim_server::serve` of a config on its own thread, as the binary would run it.
pub struct ServerThread {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<ServeStats>,
}

impl ServerThread {
    /// Serves `config` under the node name `node` (the bus prefix is the config's).
    pub fn start(config: &Config, node: &'static str) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (config, stop) = (config.clone(), Arc::clone(&stop));
            std::thread::spawn(move || {
                let bus = ipc_types::transport::Bus::open(&config.deployment.prefix, node).unwrap();
                sim_server::serve(&bus, &config, &stop).unwrap()
            })
        };
        Self { stop, thread }
    }

    /// Stops the server and returns what it counted.
    pub fn stop(self) -> ServeStats {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

/// The next message on `inbox` within `secs` seconds; panics naming the service if none comes.
pub fn next<T: std::fmt::Debug + Copy + iceoryx2::prelude::ZeroCopySend + 'static>(
    inbox: &Inbox<T>,
    secs: u64,
) -> T {
    inbox
        .receive_timeout(Duration::from_secs(secs))
        .unwrap()
        .unwrap_or_else(|| panic!("nothing on {} within {secs} s", inbox.service()))
}

/// The state of servo tick `tick`, skipping older ones (each within 5 s).
pub fn state_of_tick(states: &Inbox<RobotState>, tick: u64) -> RobotState {
    loop {
        let s = next(states, 5);
        if s.tick == tick {
            return s;
        }
    }
}
