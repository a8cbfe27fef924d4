//! The health edge: every process's heartbeat (processes → supervisor).

use iceoryx2::prelude::ZeroCopySend;
/// The processes of a deployment.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProcessKind {
    SimServer = 1,
    Perception = 2,
    Inference = 3,
    Controller = 4,
}

impl ProcessKind {
    pub const ALL: [ProcessKind; 4] = [
        ProcessKind::SimServer,
        ProcessKind::Perception,
        ProcessKind::Inference,
        ProcessKind::Controller,
    ];

    /// The process (and binary) name.
    pub fn name(self) -> &'static str {
        match self {
            ProcessKind::SimServer => "sim-server",
            ProcessKind::Perception => "perception",
            ProcessKind::Inference => "inference",
            ProcessKind::Controller => "controller",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == code)
    }
}

/// Process life-cycle states in a [`Heartbeat`].
pub mod process_state {
    pub const STARTING: u32 = 1;
    pub const READY: u32 = 2;
    pub const STOPPING: u32 = 3;
}

/// Liveness and readiness of one process, published periodically (every process → supervisor).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct Heartbeat {
    /// A [`ProcessKind`] code.
    pub process: u32,
    pub pid: u32,
    /// Increases by one per beat.
    pub seq: u64,
    pub stamp_ns: u64,
    /// A [`process_state`] code.
    pub state: u32,
    pub _pad: u32,
    /// Messages handled since start (frames, heightmaps, proposals, ticks), for watching progress.
    pub handled: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn process_kind_names_round_trip() {
        for k in ProcessKind::ALL {
            assert_eq!(ProcessKind::from_name(k.name()), Some(k));
            assert_eq!(ProcessKind::from_code(k as u32), Some(k));
        }
        assert_eq!(ProcessKind::from_name("nope"), None);
    }
}
