//! `[workspace]` and `[perception]`: the pick workspace the heightmap covers, and the bin.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};
use crate::messages::WorkspaceBounds;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct WorkspaceConfig {
    pub bounds: WorkspaceBounds,
    /// Heightmap cell edge (m).
    pub cell_m: f64,
    /// Place workspace (the bin's inner floor), world frame (m).
    pub bin_center_m: [f64; 2],
    pub bin_inner_size_m: [f64; 2],
    pub bin_wall_height_m: f64,
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        Self {
            bounds: WorkspaceBounds::DEFAULT,
            cell_m: 0.002,
            bin_center_m: [0.0, -0.5],
            bin_inner_size_m: [0.3, 0.3],
            bin_wall_height_m: 0.08,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {}

impl Section for WorkspaceConfig {
    fn validate(&self, v: &mut Validator) {
        let b = &self.bounds;
        v.require(
            b.x_max_m > b.x_min_m && b.y_max_m > b.y_min_m && b.z_max_m > b.z_min_m,
            "workspace.bounds",
            format!("{b:?}"),
            "a workspace of non-zero size (max > min on every axis)",
        );
        v.positive("workspace.cell_m", self.cell_m);
        v.positive("workspace.bin_wall_height_m", self.bin_wall_height_m);
    }
}
