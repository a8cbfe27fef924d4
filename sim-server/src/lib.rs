//! sim-server: a physically honest UR5 cell in rapier3d with a rendered RGB-D camera. It plays
//! the robot's control box and the camera behind the same services a real driver would offer,
//! plus sim-only scene control.
//!
//! * [`world`]: table, bin, UR5 links, force-limited gripper, blocks.
//! * [`fk`]: UR5 kinematics, the tool frame and the joint-6 ↔ gripper-yaw mapping.
//! * [`servo`]: servo ticks, limit checks, protective stop.
//! * [`scene`] / [`objects`]: scene files and VPG's block set.
//! * [`camera`] / [`render`]: RGB-D frames.
//! * [`server`]: the iceoryx2 process ([`run`], [`serve`]) and [`snapshot`].

pub mod camera;
pub mod fk;
pub mod objects;
pub mod render;
pub mod scene;
pub mod server;
pub mod servo;
pub mod world;

pub use server::{run, serve, snapshot, ServeStats};
