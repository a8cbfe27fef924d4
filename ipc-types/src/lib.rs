//! The qpick message contract: every type, service name, unit and frame convention that
//! crosses a process boundary, plus the thin transport layer that speaks it over iceoryx2,
//! and the files one process writes and another reads back ([`records`]).
//!
//! Units are SI (m, rad, s, N) unless a field's name says otherwise; frames are right-handed
//! with z up (REP-103); the robot base frame is the world frame; the camera optical frame has
//! z forward, x right and y down. Stamps are `CLOCK_MONOTONIC` nanoseconds.

pub mod config;
pub mod conventions;
pub mod heap;
pub mod messages;
pub mod process;
pub mod realtime;
pub mod records;
pub mod robot_model;
pub mod services;
pub mod stage;
pub mod time;
pub mod transport;

pub use config::Config;
pub use conventions::*;
pub use messages::*;
/// The receive side of every inbox (in the crate root so that `use ipc_types::*` brings it).
pub use transport::Receive;
