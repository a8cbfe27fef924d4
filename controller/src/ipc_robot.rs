//! The robot seam over iceoryx2: robot state in, servo set-points out.

use std::time::{Duration, Instant};

use ipc_types::messages::{RobotState, ServoCommand};
use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Outbox, Receive, TransportError};

use crate::servo::{RobotLink, ServoError};

/// Longest single blocking wait, so that SIGTERM/SIGINT is noticed promptly.
pub(crate) const SLICE: Duration = Duration::from_millis(50);

/// A transport failure as the servo loop sees it.
pub(crate) fn link_err(e: TransportError) -> ServoError {
    e.into()
}

impl From<TransportError> for ServoError {
    fn from(e: TransportError) -> Self {
        match e {
            // A wait interrupted by SIGINT/SIGTERM is a termination request, not a link failure.
            TransportError::Interrupted { .. } => ServoError::Terminated,
            other => ServoError::Link(other.to_string()),
        }
    }
}

/// The robot-state and servo-command services.
pub struct IpcRobot<'b> {
    bus: &'b Bus,
    state: Inbox<RobotState>,
    command: Outbox<ServoCommand>,
}

impl<'b> IpcRobot<'b> {
    pub fn open(bus: &'b Bus) -> anyhow::Result<Self> {
        Ok(Self {
            bus,
            state: bus.inbox(&services::ROBOT_STATE)?,
            command: bus.outbox(&services::SERVO_COMMAND)?,
        })
    }
}

impl RobotLink for IpcRobot<'_> {
    fn next_state(
        &mut self,
        after: Option<u64>,
        timeout: Duration,
    ) -> Result<Option<RobotState>, ServoError> {
        let deadline = Instant::now() + timeout;
        // A newer tick, or an older one: the robot restarted (the servo loop resynchronises).
        let wanted = |s: &RobotState| after.is_none_or(|t| s.tick != t);
        loop {
            let mut newest = None;
            while let Some(s) = self.state.receive().map_err(link_err)? {
                if wanted(&s) {
                    newest = Some(s);
                }
            }
            if newest.is_some() {
                return Ok(newest);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if self.bus.termination_requested() {
                return Err(ServoError::Terminated);
            }
            if let Some(s) = self
                .state
                .receive_timeout(left.min(SLICE))
                .map_err(link_err)?
            {
                if wanted(&s) {
                    // Newer ones may be queued behind it (real time): take the newest.
                    let mut newest = s;
                    while let Some(n) = self.state.receive().map_err(link_err)? {
                        newest = n;
                    }
                    return Ok(Some(newest));
                }
            }
        }
    }

    fn poll_latest(&mut self) -> Result<Option<RobotState>, ServoError> {
        self.state.receive_latest().map_err(link_err)
    }

    fn send(&mut self, command: &ServoCommand) -> Result<(), ServoError> {
        self.command.send(*command).map_err(link_err)
    }
}
