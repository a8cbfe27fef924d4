//! The simulated RGB-D camera: the scene's colliders as render instances, the rasteriser, the
//! frame header, and PNG snapshots.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ipc_types::config::CameraConfig;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{SliceOutbox, TransportError};
use ipc_types::Config;
use ipc_types::{FrameHeader, FrameLayout, StageStamps, COLOR_ENCODING_RGB8, DEPTH_ENCODING_F32_M};
use rapier3d::prelude::ColliderHandle;

use crate::render::{mesh_from_shape, RenderInstance, RenderMesh, Renderer};
use crate::scene::Scene;
use crate::world::SimWorld;

/// Renders the world from the configured camera; meshes are cached per collider.
pub struct Camera {
    config: CameraConfig,
    renderer: Renderer,
    meshes: HashMap<ColliderHandle, RenderMesh>,
    frame_id: u64,
}

impl Camera {
    pub fn new(config: &CameraConfig) -> Camera {
        Camera {
            config: config.clone(),
            renderer: Renderer::new(config),
            meshes: HashMap::new(),
            frame_id: 0,
        }
    }

    pub fn layout(&self) -> FrameLayout {
        FrameLayout::new(self.renderer.width(), self.renderer.height())
    }

    pub fn camera_to_world(&self) -> [f64; 16] {
        self.renderer.camera_to_world()
    }

    /// Renders the current scene: (RGB8, depth in m along the optical axis, 0 = none).
    pub fn render(&mut self, world: &SimWorld) -> (&[u8], &[f32]) {
        self.sync_meshes(world);
        let instances = instances(&self.meshes, world);
        self.renderer.render(&instances)
    }

    /// Renders the current scene straight into a frame's colour and depth parts (the loaned
    /// shared memory of the message: no copy).
    pub fn render_into(&mut self, world: &SimWorld, rgb: &mut [u8], depth: &mut [f32]) {
        self.sync_meshes(world);
        let instances = instances(&self.meshes, world);
        self.renderer.render_into(&instances, rgb, depth);
    }

    /// Renders the scene straight into a loaned frame message and publishes it, answering
    /// `trigger_id`.
    pub fn publish(
        &mut self,
        frames: &SliceOutbox<FrameHeader>,
        world: &SimWorld,
        trigger_id: u64,
    ) -> Result<(), TransportError> {
        let header = self.next_header(trigger_id, monotonic_ns(), world.sim_time_ns());
        let layout = self.layout();
        frames.send_with::<TransportError>(header, layout.total_len, |h, out| {
            let (rgb, depth) = layout.parts_mut(out)?;
            self.render_into(world, rgb, depth);
            h.stamps.frame_published_ns = monotonic_ns();
            Ok(())
        })
    }

    fn sync_meshes(&mut self, world: &SimWorld) {
        self.meshes
            .retain(|h, _| world.phys.colliders.get(*h).is_some());
        for (h, c, color) in world.visible_colliders() {
            if let std::collections::hash_map::Entry::Vacant(slot) = self.meshes.entry(h) {
                if let Some(m) = mesh_from_shape(c.shape(), color) {
                    slot.insert(m);
                }
            }
        }
    }

    /// The next frame's header (frame id advanced), fully filled but for
    /// `stamps.frame_published_ns`, which the publisher sets just before sending.
    pub fn next_header(
        &mut self,
        trigger_id: u64,
        capture_ns: u64,
        sim_time_ns: u64,
    ) -> FrameHeader {
        self.frame_id += 1;
        FrameHeader {
            frame_id: self.frame_id,
            trigger_id,
            stamps: StageStamps {
                capture_ns,
                ..Default::default()
            },
            sim_time_ns,
            fx: self.config.fx,
            fy: self.config.fy,
            cx: self.config.cx,
            cy: self.config.cy,
            camera_to_world: self.renderer.camera_to_world(),
            width: self.renderer.width() as u32,
            height: self.renderer.height() as u32,
            color_encoding: COLOR_ENCODING_RGB8,
            depth_encoding: DEPTH_ENCODING_F32_M,
        }
    }
}

/// The visible colliders that have a mesh, posed for the renderer.
fn instances<'m>(
    meshes: &'m HashMap<ColliderHandle, RenderMesh>,
    world: &'m SimWorld,
) -> Vec<RenderInstance<'m>> {
    world
        .visible_colliders()
        .filter_map(|(h, c, _)| {
            meshes.get(&h).map(|mesh| RenderInstance {
                mesh,
                pose: *c.position(),
            })
        })
        .collect()
}

/// Writes `color.png` (RGB8) and `depth.png` (16-bit, millimetres, 0 = none) into `out_dir`.
pub fn write_pngs(
    out_dir: &Path,
    width: usize,
    height: usize,
    rgb: &[u8],
    depth: &[f32],
) -> anyhow::Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let color_path = out_dir.join("color.png");
    let depth_path = out_dir.join("depth.png");
    let img = image::RgbImage::from_raw(width as u32, height as u32, rgb.to_vec())
        .context("colour buffer does not match the image size")?;
    img.save(&color_path)
        .with_context(|| format!("cannot write {}", color_path.display()))?;
    let mm: Vec<u16> = depth
        .iter()
        .map(|d| {
            if d.is_finite() && *d > 0.0 {
                (d * 1000.0).round().clamp(0.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let img =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width as u32, height as u32, mm)
            .context("depth buffer does not match the image size")?;
    img.save(&depth_path)
        .with_context(|| format!("cannot write {}", depth_path.display()))?;
    Ok((color_path, depth_path))
}

/// Loads `scene_path`, renders one frame and writes `color.png` and `depth.png` (16-bit mm)
/// into `out_dir`. Returns the two paths.
pub fn snapshot(
    config: &Config,
    scene_path: &Path,
    out_dir: &Path,
) -> anyhow::Result<(std::path::PathBuf, std::path::PathBuf)> {
    let scene = Scene::load(scene_path)?;
    let mut world = SimWorld::new(config)?;
    world.load_scene(&scene);
    let mut camera = Camera::new(&config.camera);
    let layout = camera.layout();
    let (rgb, depth) = camera.render(&world);
    write_pngs(out_dir, layout.width, layout.height, rgb, depth)
}
