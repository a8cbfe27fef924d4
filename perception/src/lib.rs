//! The perception process: camera frames in, colour and depth heightmaps out.
//!
//! [`project`] is the projection itself (pure, unit-tested); [`node`] the per-frame work
//! (validation, stamps, writing the message); [`stage`] its handler on the stage runner
//! ([`serve`], and [`run`], the process entry point used by `main.rs`).

pub mod node;
pub mod project;
pub mod stage;

pub use node::PerceptionNode;
pub use project::{project, project_naive, Heightmap, Projector};
pub use stage::{run, serve, ServeStats};
