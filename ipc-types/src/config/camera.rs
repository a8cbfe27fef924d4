//! `[camera]`: the RGB-D camera's image, intrinsics, pose and noise.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Image size (pixels).
    pub width: u32,
    pub height: u32,
    /// Pinhole focal lengths (pixels).
    pub fx: f64,
    pub fy: f64,
    /// Principal point (pixels from the top-left corner).
    pub cx: f64,
    pub cy: f64,
    /// Camera position in the world (m).
    pub position_m: [f64; 3],
    /// Point the optical axis passes through (m).
    pub look_at_m: [f64; 3],
    /// World direction the top of the image faces.
    pub up: [f64; 3],
    /// Gaussian depth noise σ (m); 0 disables.
    pub depth_noise_std_m: f64,
    /// Gaussian colour noise σ (0–255 levels); 0 disables.
    pub color_noise_std: f64,
    pub near_m: f64,
    pub far_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 450.0,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            position_m: [0.5, 0.0, 0.7],
            look_at_m: [0.5, 0.0, 0.0],
            up: [1.0, 0.0, 0.0],
            depth_noise_std_m: 0.0,
            color_noise_std: 0.0,
            near_m: 0.05,
            far_m: 3.0,
        }
    }
}

impl Section for CameraConfig {
    fn validate(&self, v: &mut Validator) {
        let size_ok = |n: u32| (1..=8192).contains(&n);
        v.require(
            size_ok(self.width) && size_ok(self.height),
            "camera.width",
            format!("{}x{}", self.width, self.height),
            "1..=8192 pixels each way",
        );
        v.positive("camera.fx", self.fx);
        v.positive("camera.fy", self.fy);
        v.positive("camera.near_m", self.near_m);
        v.require(
            self.far_m > self.near_m,
            "camera.far_m",
            self.far_m,
            "greater than camera.near_m",
        );
        v.require(
            self.depth_noise_std_m >= 0.0 && self.color_noise_std >= 0.0,
            "camera.depth_noise_std_m",
            self.depth_noise_std_m,
            "noise σ ≥ 0",
        );
    }
}
