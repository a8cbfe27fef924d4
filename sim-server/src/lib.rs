//! sim-server: a physically honest UR5 cell in rapier3d with a rendered RGB-D camera. It plays
//! the robot's control box and the camera behind the same services a real driver would offer,
//! plus sim-only scene control.
//!
//! * [`world`]: table, bin, UR5 links, force-limited gripper, blocks.
//! * [`fk`]: UR5 kinematics, the tool frame and the joint-6 ↔ gripper-yaw mapping.
//! * [`servo`]: servo ticks, limit checks, protective stop.
//! * [`scene`] / [`objects`]: scene files and VPG's block set.
//! * [`packed`]: blocks pressed together side by side (VPG's adversarial arrangements).
//! * [`camera`] / [`render`]: RGB-D frames.
//! * [`requests`]: robot dashboard and sim-only control requests.
//! * [`stage`]: the process's handlers on the stage runner ([`run`], [`serve`]).
//!
//! Message flow:
//! * lockstep: state `t` is published at start and after every step, and re-published every
//!   ~50 ms while no command arrives; a `ServoCommand{tick: t+1}` is applied, one servo tick is
//!   stepped, and state `t+1` carries `applied_command_tick`/`applied_command_stamp_ns`.
//!   Commands for any other tick are ignored (logged). During protective stop a command still
//!   advances the tick (the arm holds; `applied_command_tick` stays at the last applied one).
//! * realtime: a wall-clock interval steps the servo with the newest command; a tick without a
//!   fresh command holds the last set-point and counts in `late_commands`.
//! * `CameraTrigger` → a frame rendered straight into shared memory, echoing `trigger_id`.
//! * `SimControlRequest` (reset, load scene, ground truth) → `SimControlResponse`;
//!   `RobotRequest{ClearProtectiveStop}` → `RobotResponse`.

pub mod camera;
pub mod fk;
pub mod objects;
pub mod packed;
pub mod render;
pub mod requests;
pub mod scene;
pub mod servo;
pub mod stage;
pub mod world;

pub use camera::snapshot;
pub use stage::{run, serve, ServeStats};
