//! `[sim]`: the physics simulator and the scenes it drops.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Solver substeps of each physics step (rapier's `num_solver_iterations`).
    pub substeps: u32,
    /// Longest physics step (s): a servo tick is split into ⌈period / this⌉ physics steps.
    pub physics_dt_max_s: f64,
    /// Contact stiffness natural frequency (Hz); rapier's default of 30 lets fingers sink.
    pub contact_natural_frequency_hz: f64,
    /// Pad–block friction coefficient.
    pub finger_friction: f64,
    /// Block–table and block–block friction coefficient.
    pub object_friction: f64,
    /// Density of the blocks (kg/m³), wooden toy blocks ≈ 600–700.
    pub object_density_kg_m3: f64,
    /// Objects dropped by a reset when the request does not say.
    pub default_object_count: u32,
    /// Seed of the first automatic scene.
    pub seed: u64,
    /// Scene file to load at start instead of a random drop (empty: random).
    pub scene: String,
    /// Share of random resets (the training refills and the first automatic scene) that lay
    /// their blocks out packed side by side, in rows as the packed suite's scenes are, instead
    /// of dropping them; 0 drops every scene as the paper does.
    pub packed_reset_fraction: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substeps: 4,
            physics_dt_max_s: 1.0 / 240.0,
            contact_natural_frequency_hz: 240.0,
            finger_friction: 0.7,
            object_friction: 0.6,
            object_density_kg_m3: 650.0,
            default_object_count: 10,
            seed: 1,
            scene: String::new(),
            packed_reset_fraction: 0.0,
        }
    }
}

impl Section for SimConfig {
    fn validate(&self, v: &mut Validator) {
        v.require(
            (1..=64).contains(&self.substeps),
            "sim.substeps",
            self.substeps,
            "1..=64",
        );
        v.positive(
            "sim.contact_natural_frequency_hz",
            self.contact_natural_frequency_hz,
        );
        v.positive("sim.physics_dt_max_s", self.physics_dt_max_s);
        v.positive("sim.finger_friction", self.finger_friction);
        v.positive("sim.object_friction", self.object_friction);
        v.positive("sim.object_density_kg_m3", self.object_density_kg_m3);
        v.require(
            (0.0..=1.0).contains(&self.packed_reset_fraction),
            "sim.packed_reset_fraction",
            self.packed_reset_fraction,
            "0.0..=1.0",
        );
    }
}
