// Index loops over the six joints read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

//! The qpick robot program: UR5 kinematics, jerk-limited trajectories, the servo loop, the
//! grasp and place primitives, rewards and the episode loop.

pub mod drive;
pub mod episode;
pub mod eval;
pub mod ipc_env;
pub mod ipc_robot;
pub mod kinematics;
pub mod observation;
pub mod policy;
pub mod primitives;
pub mod reward;
pub mod servo;
pub mod stage;
pub mod trajectory;
pub mod transition_log;

pub use stage::run;
