//! The `qpick` command-line tool: supervisor, config check, benchmarks and the experiment
//! commands. The binary in `main.rs` only parses arguments and calls in here.

pub mod bench;
pub mod cli;
pub mod conformance;
pub mod cycle_time;
pub mod eval;
pub mod eval_summary;
pub mod plot;
pub mod profile;
pub mod realtime_bench;
pub mod replay_driver;
pub mod report;
pub mod scenes;
pub mod ship;
pub mod supervisor;
pub mod taps;
pub mod train;
pub mod training_log;
pub mod viewer;
