// Index loops over the six joints read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

//! The qpick robot program: UR5 kinematics, jerk-limited trajectories, the servo loop, the
//! grasp and place primitives, rewards and the episode loop.

pub mod drive;
pub mod episode;
pub mod eval;
pub mod finger_clearance;
pub mod guarded;
pub mod ipc_env;
pub mod ipc_robot;
pub mod kinematics;
pub mod learner_link;
pub mod observation;
pub mod phase_clock;
pub mod place;
pub mod policy;
pub mod primitives;
pub mod push;
pub mod reward;
pub mod servo;
pub mod stage;
pub mod trajectory;
pub mod transition_log;

pub use stage::run;

/// A fresh scratch directory for a test (what a previous run left there removed).
#[cfg(test)]
pub(crate) fn test_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}
