//! The qpick robot program: UR5 kinematics, jerk-limited trajectories, the servo loop, the
//! grasp and place primitives, rewards and the episode loop.

pub mod kinematics;
pub mod trajectory;
pub mod servo;
pub mod primitives;
pub mod episode;
