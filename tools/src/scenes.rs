//! Scene-file tools: the paper's evaluation suite (generated once with seeds that training
//! never uses, then committed) and snapshots for looking at a scene.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ipc_types::config::Config;
use nalgebra::{Quaternion, UnitQuaternion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_server::objects::{ShapeKind, COLORS};
use sim_server::scene::{Scene, SceneObject};
use sim_server::world::SimWorld;

/// Seeds of the evaluation suite start here; training resets use `controller.seed +
/// iteration`, far below.
pub const EVAL_SEED_BASE: u64 = 9_000_000;

/// The three densities of the paper's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Density {
    /// 6–7 objects spread out, not touching.
    Sparse,
    /// 9–10 objects in contact.
    Medium,
    /// 20–30 objects piled.
    Dense,
}

impl Density {
    pub const ALL: [Density; 3] = [Density::Sparse, Density::Medium, Density::Dense];

    pub fn name(self) -> &'static str {
        match self {
            Density::Sparse => "sparse",
            Density::Medium => "medium",
            Density::Dense => "dense",
        }
    }
}

fn flat_object(rng: &mut StdRng, x: f64, y: f64) -> SceneObject {
    SceneObject {
        shape: ShapeKind::ALL[rng.random_range(0..ShapeKind::ALL.len())],
        position_m: [x, y, 0.06],
        orientation_rpy: [0.0, 0.0, rng.random_range(0.0..std::f64::consts::PI)],
        color: COLORS[rng.random_range(0..COLORS.len())],
        scale: 1.0,
    }
}

/// Builds one scene in the simulator and returns its settled objects as a scene.
pub fn generate(config: &Config, density: Density, seed: u64, name: &str) -> Result<Scene> {
    let mut world = SimWorld::new(config).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut rng = StdRng::seed_from_u64(seed);
    let ws = config.workspace.bounds;
    let (cx, cy) = (
        (ws.x_min_m + ws.x_max_m) / 2.0,
        (ws.y_min_m + ws.y_max_m) / 2.0,
    );
    match density {
        Density::Sparse => {
            // Distinct cells of a 3 × 3 grid, jittered: spread out, never touching.
            let n = rng.random_range(6..=7);
            let mut cells: Vec<(usize, usize)> =
                (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).collect();
            for k in (1..cells.len()).rev() {
                cells.swap(k, rng.random_range(0..=k));
            }
            let pitch = 0.13;
            for &(i, j) in cells.iter().take(n) {
                let x = cx + (i as f64 - 1.0) * pitch + rng.random_range(-0.015..0.015);
                let y = cy + (j as f64 - 1.0) * pitch + rng.random_range(-0.015..0.015);
                world.add_object(&flat_object(&mut rng, x, y));
            }
        }
        Density::Medium => {
            // A cluster: objects side by side around a centre so that they touch.
            let n = rng.random_range(9..=10);
            let (ox, oy) = (
                cx + rng.random_range(-0.05..0.05),
                cy + rng.random_range(-0.05..0.05),
            );
            for _ in 0..n {
                let r = rng.random_range(0.0..0.09);
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                world.add_object(&flat_object(&mut rng, ox + r * a.cos(), oy + r * a.sin()));
            }
        }
        Density::Dense => {
            let n = rng.random_range(20..=30);
            world.reset_random(seed, n);
        }
    }
    world.settle(3.0);
    let mut objects = Vec::new();
    for (i, o) in world.objects().iter().enumerate() {
        let Some(p) = world.object_pose(i) else {
            continue;
        };
        let t = p.translation;
        if !ws.contains_xy(t.x as f64, t.y as f64) {
            continue;
        }
        let q = p.rotation;
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        ));
        let (roll, pitch, yaw) = rot.euler_angles();
        objects.push(SceneObject {
            shape: o.shape,
            position_m: [t.x as f64, t.y as f64, t.z as f64],
            orientation_rpy: [roll, pitch, yaw],
            color: o.color,
            scale: o.scale,
        });
    }
    Ok(Scene {
        name: Some(name.to_string()),
        objects,
    })
}

/// A scene in the scene-file format (the simulator issue's, kept exactly).
pub fn to_toml(scene: &Scene, comment: &str) -> String {
    let mut out = format!("# {comment}\n");
    if let Some(n) = &scene.name {
        let _ = writeln!(out, "name = \"{n}\"");
    }
    for o in &scene.objects {
        let p = o.position_m;
        let r = o.orientation_rpy;
        let c = o.color;
        let _ = write!(
            out,
            "\n[[object]]\nshape = \"{}\"\nposition = [{:.4}, {:.4}, {:.4}]\norientation = [{:.4}, {:.4}, {:.4}]\ncolor = [{}, {}, {}]\n",
            o.shape.name(),
            p[0],
            p[1],
            p[2],
            r[0],
            r[1],
            r[2],
            c[0],
            c[1],
            c[2]
        );
    }
    out
}

/// Writes the paper suite: three scenes of each density.
pub fn generate_paper_suite(config: &Config, out: &Path, seed_base: u64) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut paths = Vec::new();
    for (d, density) in Density::ALL.into_iter().enumerate() {
        for i in 0..3u64 {
            let seed = seed_base + 100 * d as u64 + i;
            let name = format!("{}-{:02}", density.name(), i + 1);
            let scene = generate(config, density, seed, &name)?;
            let path = out.join(format!("{name}.toml"));
            let comment = format!(
                "qpick paper suite: {} scene, seed {seed}, generated by `qpick sim generate-suite --seed-base {seed_base}` ({} objects, settled)",
                density.name(),
                scene.objects.len()
            );
            std::fs::write(&path, to_toml(&scene, &comment))
                .with_context(|| format!("cannot write {}", path.display()))?;
            // The written file must read back through the simulator's own parser.
            Scene::load(&path).map_err(|e| anyhow::anyhow!("{e}"))?;
            paths.push(path);
        }
    }
    Ok(paths)
}
