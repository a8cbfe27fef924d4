//! Scene-file tools: evaluation suites, generated once with seeds that training never uses and
//! then committed (`qpick sim generate-suite --kind paper|flat|tilted|packed`).
//!
//! * `paper` (scenes/paper): the paper's protocol as first generated, 3 scenes per density.
//! * `flat` (scenes/flat): sparse (6–7 blocks spread out, none touching) and medium (9–10
//!   blocks in one touching cluster) lying flat at random yaw; dense a pile of
//!   [`DENSE_PILE_OBJECTS`] dropped exactly as training resets drop them
//!   ([`SimWorld::reset_random`]).
//! * `tilted` (scenes/tilted): every block dropped one at a time at a random roll, pitch and
//!   yaw from just above the table (1 cm under its lowest possible point), as training resets
//!   drop them. Sparse: the flat sparse layout, dropped. Medium: laid out as the flat cluster
//!   is (each block slid in until it touches), but each block slides in at its tilted drop
//!   pose against the settled cluster and is dropped there; dropping the flat cluster's
//!   positions as they are scatters it (blocks topple away), so a drop that breaks the
//!   cluster is undone and redrawn. Dense: the same pile style as `flat`.
//! * `packed` (scenes/packed): one class, VPG's adversarial arrangements
//!   ([`sim_server::packed`]): clusters of cuboid blocks pressed together side by side in
//!   tight rows, [`PACKED_OBJECTS`] blocks in all. A grasp finds no room for the fingers
//!   between blocks.
//!
//! Every scene is settled in the simulator before it is written; blocks that left the
//! workspace are left out of the file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ipc_types::config::Config;
use nalgebra::{Quaternion, UnitQuaternion};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim_server::objects::{ShapeKind, COLORS};
use sim_server::packed;
use sim_server::scene::{Scene, SceneObject};
use sim_server::world::SimWorld;

/// Seeds of the paper evaluation suite start here; training resets use `controller.seed +
/// iteration`, far below.
pub const EVAL_SEED_BASE: u64 = 9_000_000;
/// Seeds of the flat suite (distinct from training and from the paper suite).
pub const FLAT_SEED_BASE: u64 = 9_100_000;
/// Seeds of the tilted suite.
pub const TILTED_SEED_BASE: u64 = 9_200_000;
/// Seeds of the packed suite.
pub const PACKED_SEED_BASE: u64 = 9_300_000;

/// Objects in a dense scene of the flat and tilted suites: one training-style pile.
pub const DENSE_PILE_OBJECTS: usize = 20;
/// Least gap between two objects of a sparse scene (m): spread out, never touching.
const SPARSE_CLEARANCE_M: f64 = 0.015;
/// Gap a medium cluster's objects are slid in to (m): touching, not interpenetrating.
const CLUSTER_GAP_M: f64 = 0.0003;
/// Largest gap (m) that still counts as touching in a settled medium cluster.
const TOUCH_GAP_M: f64 = 0.002;
/// How far an object's centre stays inside the workspace edge when laid out (m).
const LAYOUT_MARGIN_M: f64 = 0.04;
/// Clearance of a tilted object's lowest possible point above the table when dropped (m).
const DROP_HEIGHT_M: f64 = 0.01;
/// Largest gap (m) at which a settled packed block still counts as touching its neighbour.
pub const PACKED_TOUCH_M: f64 = 0.001;
/// Blocks of a packed scene in all.
const PACKED_OBJECTS: std::ops::RangeInclusive<usize> = 12..=20;
/// Which suite `qpick sim generate-suite` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SuiteKind {
    /// The paper's protocol as first generated (scenes/paper): 3 per density.
    Paper,
    /// Sparse and medium lying flat at random yaw; dense a training-style pile of 20.
    Flat,
    /// The flat layouts dropped at random roll, pitch and yaw; dense the same pile style.
    Tilted,
    /// One class: 2–4 clusters of cuboids pressed together side by side, 12–20 in all.
    Packed,
}

impl SuiteKind {
    pub const ALL: [SuiteKind; 4] = [
        SuiteKind::Paper,
        SuiteKind::Flat,
        SuiteKind::Tilted,
        SuiteKind::Packed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SuiteKind::Paper => "paper",
            SuiteKind::Flat => "flat",
            SuiteKind::Tilted => "tilted",
            SuiteKind::Packed => "packed",
        }
    }

    pub fn from_name(name: &str) -> Option<SuiteKind> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    pub fn default_seed_base(self) -> u64 {
        match self {
            SuiteKind::Paper => EVAL_SEED_BASE,
            SuiteKind::Flat => FLAT_SEED_BASE,
            SuiteKind::Tilted => TILTED_SEED_BASE,
            SuiteKind::Packed => PACKED_SEED_BASE,
        }
    }

    pub fn default_per_class(self) -> u32 {
        match self {
            SuiteKind::Paper => 3,
            SuiteKind::Flat | SuiteKind::Tilted | SuiteKind::Packed => 5,
        }
    }

    /// The classes of the suite, in file order.
    pub fn densities(self) -> &'static [Density] {
        match self {
            SuiteKind::Packed => &[Density::Packed],
            _ => &Density::ALL,
        }
    }
}

/// The three densities of the paper's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Density {
    /// 6–7 objects spread out, not touching.
    Sparse,
    /// 9–10 objects in contact.
    Medium,
    /// A settled pile (paper suite: 20–30 objects; flat and tilted suites: 20 dropped).
    Dense,
    /// The packed suite's one class: clusters of blocks pressed together side by side.
    Packed,
}

impl Density {
    /// The paper's three densities (the classes of the paper, flat and tilted suites).
    pub const ALL: [Density; 3] = [Density::Sparse, Density::Medium, Density::Dense];

    pub fn name(self) -> &'static str {
        match self {
            Density::Sparse => "sparse",
            Density::Medium => "medium",
            Density::Dense => "dense",
            Density::Packed => "packed",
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

/// Builds one scene of the paper suite in the simulator and returns its settled objects as a scene.
pub fn generate(config: &Config, density: Density, seed: u64, name: &str) -> Result<Scene> {
    let mut world = suite_world(config)?;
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
        Density::Packed => return generate_kind(config, SuiteKind::Packed, density, seed, name),
    }
    world.settle(3.0);
    Ok(read_back(&world, config, name))
}

/// The world's blocks as a scene, leaving out any whose centre left the workspace volume.
fn read_back(world: &SimWorld, config: &Config, name: &str) -> Scene {
    let ws = config.workspace.bounds;
    let mut objects = Vec::new();
    for (i, o) in world.objects().iter().enumerate() {
        let Some(p) = world.object_pose(i) else {
            continue;
        };
        let t = p.translation;
        let inside = ws.contains_xy(t.x as f64, t.y as f64)
            && (ws.z_min_m..=ws.z_max_m).contains(&(t.z as f64));
        if !inside {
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
    Scene {
        name: Some(name.to_string()),
        objects,
    }
}

fn random_block(rng: &mut StdRng) -> (ShapeKind, [u8; 3]) {
    (
        ShapeKind::ALL[rng.random_range(0..ShapeKind::ALL.len())],
        COLORS[rng.random_range(0..COLORS.len())],
    )
}

fn inside_layout(config: &Config, x: f64, y: f64) -> bool {
    let ws = config.workspace.bounds;
    x >= ws.x_min_m + LAYOUT_MARGIN_M
        && x <= ws.x_max_m - LAYOUT_MARGIN_M
        && y >= ws.y_min_m + LAYOUT_MARGIN_M
        && y <= ws.y_max_m - LAYOUT_MARGIN_M
}

fn workspace_centre(config: &Config) -> (f64, f64) {
    let ws = config.workspace.bounds;
    (
        (ws.x_min_m + ws.x_max_m) / 2.0,
        (ws.y_min_m + ws.y_max_m) / 2.0,
    )
}

/// 6–7 blocks lying flat at random yaw in distinct cells of a jittered 3 × 3 grid, each at
/// least [`SPARSE_CLEARANCE_M`] from every other.
fn sparse_layout(config: &Config, rng: &mut StdRng) -> Result<Vec<SceneObject>> {
    let (cx, cy) = workspace_centre(config);
    let n = rng.random_range(6..=7);
    let mut cells: Vec<(usize, usize)> = (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).collect();
    for k in (1..cells.len()).rev() {
        cells.swap(k, rng.random_range(0..=k));
    }
    let pitch = 0.13;
    let mut objects: Vec<SceneObject> = Vec::new();
    for &(i, j) in cells.iter().take(n) {
        let (shape, color) = random_block(rng);
        let mut placed = None;
        for _ in 0..200 {
            let x = cx + (i as f64 - 1.0) * pitch + rng.random_range(-0.015..0.015);
            let y = cy + (j as f64 - 1.0) * pitch + rng.random_range(-0.015..0.015);
            let o = SceneObject::lying_flat(
                shape,
                color,
                x,
                y,
                rng.random_range(0.0..std::f64::consts::PI),
            );
            if inside_layout(config, x, y)
                && objects
                    .iter()
                    .all(|p| p.clearance(&o) >= SPARSE_CLEARANCE_M)
            {
                placed = Some(o);
                break;
            }
        }
        objects.push(placed.with_context(|| {
            format!(
                "sparse layout: no spot {} mm clear of the others in grid cell ({i}, {j})",
                SPARSE_CLEARANCE_M * 1e3
            )
        })?);
    }
    Ok(objects)
}

/// The workspace centre moved by up to 3 cm each way: where a cluster starts.
fn jittered_centre(config: &Config, rng: &mut StdRng) -> (f64, f64) {
    let (cx, cy) = workspace_centre(config);
    (
        cx + rng.random_range(-0.03..0.03),
        cy + rng.random_range(-0.03..0.03),
    )
}

/// 9–10 blocks lying flat at random yaw in one cluster: the first near the workspace centre,
/// each next one slid in from a random direction until it touches the cluster.
fn cluster_layout(config: &Config, rng: &mut StdRng) -> Result<Vec<SceneObject>> {
    let (cx, cy) = jittered_centre(config, rng);
    let n = rng.random_range(9..=10);
    let (shape, color) = random_block(rng);
    let mut objects = vec![SceneObject::lying_flat(
        shape,
        color,
        cx,
        cy,
        rng.random_range(0.0..std::f64::consts::PI),
    )];
    while objects.len() < n {
        let (shape, color) = random_block(rng);
        let yaw = rng.random_range(0.0..std::f64::consts::PI);
        let block = SceneObject::lying_flat(shape, color, cx, cy, yaw);
        let placed = (0..100).find_map(|_| {
            slide_in(&block, &objects, cx, cy, rng)
                .filter(|o| inside_layout(config, o.position_m[0], o.position_m[1]))
        });
        objects.push(placed.context("medium layout: no direction to slide a block in from")?);
    }
    Ok(objects)
}

/// `block` (its height and orientation kept) slid in toward (cx, cy) from a random direction
/// until it comes within [`CLUSTER_GAP_M`] of one of `others`, never into one; `None` if it
/// found no contact.
fn slide_in(
    block: &SceneObject,
    others: &[SceneObject],
    cx: f64,
    cy: f64,
    rng: &mut StdRng,
) -> Option<SceneObject> {
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    let (dx, dy) = (a.cos(), a.sin());
    // March in along the ray by most of the current gap (a translation by less than the gap
    // cannot reach into another block; GJK's distance is only good to about 1 % at range, hence
    // the 0.8) until the gap closes, then make sure it did not overshoot.
    let mut r = 0.3;
    let mut o = block.clone();
    for _ in 0..500 {
        o.position_m[0] = cx + r * dx;
        o.position_m[1] = cy + r * dy;
        let gap = others
            .iter()
            .map(|p| p.clearance(&o))
            .fold(f64::INFINITY, f64::min);
        if gap <= CLUSTER_GAP_M + 1e-4 {
            let mut all = others.to_vec();
            all.push(o.clone());
            let clear = Scene {
                name: None,
                objects: all,
            }
            .spawn_penetrations()
            .iter()
            .all(|p| p.depth_m() < 1e-4);
            return clear.then_some(o);
        }
        r -= 0.8 * (gap - CLUSTER_GAP_M);
        if r < 0.0 {
            return None;
        }
    }
    None
}

/// A random roll, pitch and yaw, the block raised so that its lowest possible point is
/// [`DROP_HEIGHT_M`] above the table.
fn tilt(rng: &mut StdRng, mut o: SceneObject) -> SceneObject {
    let tau = std::f64::consts::TAU;
    let [sx, sy, sz] = o.shape.size_m();
    let radius = (sx * sx + sy * sy + sz * sz).sqrt() / 2.0 * o.scale;
    o.position_m[2] = radius + DROP_HEIGHT_M;
    o.orientation_rpy = [
        rng.random_range(0.0..tau),
        rng.random_range(0.0..tau),
        rng.random_range(0.0..tau),
    ];
    o
}

/// An empty cell for a suite's scene. Its random piles are dropped, whatever share of
/// training resets the config packs.
fn suite_world(config: &Config) -> Result<SimWorld> {
    let mut config = config.clone();
    config.sim.packed_reset_fraction = 0.0;
    SimWorld::new(&config).map_err(|e| anyhow::anyhow!("{e}"))
}

/// A world holding `objects` at their poses, settled.
fn world_with(config: &Config, objects: &[SceneObject]) -> Result<SimWorld> {
    let mut world = suite_world(config)?;
    for o in objects {
        world.add_object(o);
    }
    world.settle(3.0);
    Ok(world)
}

/// Drops `o` into the world as `SimWorld::reset_random` drops a block, and lets it settle.
fn drop_block(world: &mut SimWorld, o: &SceneObject) {
    world.add_object(o);
    world.run_for(0.12);
    world.settle(2.0);
}

/// A tilted medium cluster, built as the flat one is: 9–10 blocks, the first dropped near the
/// workspace centre, each next one slid in toward the cluster at its drop height and pose
/// (random roll, pitch, yaw) until it touches, then dropped; a drop that leaves the cluster in
/// pieces (a block toppled away, or knocked another off) is undone and redrawn. `None` when a
/// block found no drop that keeps the cluster whole.
fn tilted_cluster(config: &Config, rng: &mut StdRng, name: &str) -> Result<Option<Scene>> {
    let (cx, cy) = jittered_centre(config, rng);
    let n = rng.random_range(9..=10);
    let (shape, color) = random_block(rng);
    let first = tilt(rng, SceneObject::lying_flat(shape, color, cx, cy, 0.0));
    let mut world = world_with(config, &[])?;
    drop_block(&mut world, &first);
    let mut scene = read_back(&world, config, name);
    while scene.objects.len() < n {
        let (shape, color) = random_block(rng);
        let mut accepted = None;
        for _ in 0..30 {
            let block = tilt(rng, SceneObject::lying_flat(shape, color, cx, cy, 0.0));
            let Some(o) = slide_in(&block, &scene.objects, cx, cy, rng)
                .or_else(|| Some(block.clone()))
                .filter(|o| inside_layout(config, o.position_m[0], o.position_m[1]))
            else {
                continue;
            };
            let mut trial = world_with(config, &scene.objects)?;
            drop_block(&mut trial, &o);
            let after = read_back(&trial, config, name);
            if after.objects.len() == scene.objects.len() + 1 && is_one_cluster(&after, TOUCH_GAP_M)
            {
                accepted = Some((trial, after));
                break;
            }
        }
        let Some((trial, after)) = accepted else {
            return Ok(None);
        };
        world = trial;
        scene = after;
    }
    world.settle(3.0);
    Ok(Some(read_back(&world, config, name)))
}

/// How many objects of a scene have a neighbour within `gap_m`.
pub fn touching_count(scene: &Scene, gap_m: f64) -> usize {
    let o = &scene.objects;
    (0..o.len())
        .filter(|&a| (0..o.len()).any(|b| b != a && o[a].clearance(&o[b]) <= gap_m))
        .count()
}

/// A packed scene, settled: layouts are redrawn from the same random stream until one keeps
/// every block in the workspace, none tipped, each touching a neighbour within
/// [`PACKED_TOUCH_M`] after settling.
fn packed_scene(config: &Config, seed: u64, name: &str) -> Result<Scene> {
    let mut rng = StdRng::seed_from_u64(seed);
    for _ in 0..20 {
        let Some(layout) = packed::layout(&config.workspace.bounds, PACKED_OBJECTS, &mut rng)
        else {
            continue;
        };
        let n = layout.len();
        let mut world = world_with(config, &[])?;
        for o in &layout {
            world.add_object(o);
        }
        if world.settle(3.0).is_none() {
            world.settle(6.0);
        }
        let scene = read_back(&world, config, name);
        if scene.objects.len() == n
            && !scene.objects.iter().any(|o| is_tipped(o, 0.05))
            && touching_count(&scene, PACKED_TOUCH_M) == n
        {
            return Ok(scene);
        }
    }
    anyhow::bail!(
        "packed scene, seed {seed}: 20 layouts in a row found no room for a cluster, or lost, \
         tipped or separated a block while settling"
    )
}

/// Whether a block is off its flat rest: roll or pitch beyond `limit_rad`.
pub fn is_tipped(o: &SceneObject, limit_rad: f64) -> bool {
    o.orientation_rpy[0].abs() > limit_rad || o.orientation_rpy[1].abs() > limit_rad
}

/// Smallest gap between two objects of a scene at their file poses (m).
pub fn min_clearance(scene: &Scene) -> f64 {
    let mut best = f64::INFINITY;
    for (b, ob) in scene.objects.iter().enumerate() {
        for oa in &scene.objects[..b] {
            best = best.min(oa.clearance(ob));
        }
    }
    best
}

/// Whether the objects form one cluster: every object reachable from the first through gaps
/// of at most `gap_m`.
pub fn is_one_cluster(scene: &Scene, gap_m: f64) -> bool {
    let n = scene.objects.len();
    let mut reached = vec![false; n];
    let mut stack = vec![0];
    if n > 0 {
        reached[0] = true;
    }
    while let Some(a) = stack.pop() {
        for (b, ob) in scene.objects.iter().enumerate() {
            if !reached[b] && scene.objects[a].clearance(ob) <= gap_m {
                reached[b] = true;
                stack.push(b);
            }
        }
    }
    reached.into_iter().all(|r| r)
}

/// Builds one scene of the flat or tilted suite in the simulator and returns its settled
/// objects (those still in the workspace) as a scene. Sparse and medium layouts are redrawn
/// from the same random stream until the settled scene keeps its class (sparse: 6–7 objects,
/// none within [`TOUCH_GAP_M`]; medium: 9–10 objects in one touching cluster; flat: no block
/// tipped), so a seed always gives the same scene.
pub fn generate_kind(
    config: &Config,
    kind: SuiteKind,
    density: Density,
    seed: u64,
    name: &str,
) -> Result<Scene> {
    if density == Density::Packed {
        return packed_scene(config, seed, name);
    }
    if kind == SuiteKind::Paper {
        return generate(config, density, seed, name);
    }
    if density == Density::Dense {
        let mut world = world_with(config, &[])?;
        world.reset_random(seed, DENSE_PILE_OBJECTS);
        return Ok(read_back(&world, config, name));
    }
    let mut rng = StdRng::seed_from_u64(seed);
    for _ in 0..20 {
        let (scene, n) = match (kind, density) {
            (SuiteKind::Tilted, Density::Medium) => match tilted_cluster(config, &mut rng, name)? {
                Some(scene) => {
                    let n = scene.objects.len();
                    (scene, n)
                }
                None => continue,
            },
            _ => {
                let layout = match density {
                    Density::Sparse => sparse_layout(config, &mut rng)?,
                    _ => cluster_layout(config, &mut rng)?,
                };
                let n = layout.len();
                let mut world = world_with(config, &[])?;
                if kind == SuiteKind::Tilted {
                    // Dropped one at a time, as `SimWorld::reset_random` drops a pile.
                    for o in layout {
                        let o = tilt(&mut rng, o);
                        world.add_object(&o);
                        world.run_for(0.12);
                    }
                } else {
                    for o in &layout {
                        world.add_object(o);
                    }
                }
                if world.settle(3.0).is_none() {
                    world.settle(6.0);
                }
                (read_back(&world, config, name), n)
            }
        };
        let keeps_class = scene.objects.len() == n
            && match density {
                Density::Sparse => min_clearance(&scene) > TOUCH_GAP_M,
                _ => is_one_cluster(&scene, TOUCH_GAP_M),
            }
            && (kind == SuiteKind::Tilted || !scene.objects.iter().any(|o| is_tipped(o, 0.05)));
        if keeps_class {
            return Ok(scene);
        }
    }
    anyhow::bail!(
        "{} {} scene, seed {seed}: 20 layouts in a row lost an object, touched (sparse), fell \
         apart (medium) or tipped a block (flat) while settling",
        kind.name(),
        density.name()
    )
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

/// Writes a suite: `per_class` scenes of each of its classes ([`SuiteKind::densities`]), named
/// `sparse-01.toml` … (packed: `packed-01.toml` …), seeds
/// `seed_base + 100 × class + index`. `command` (the command line that regenerates the suite)
/// goes into each file's header. Every file is read back through [`Scene::load`] (parser and
/// spawn-overlap check) and must keep every object in the workspace.
pub fn generate_suite(
    config: &Config,
    kind: SuiteKind,
    out: &Path,
    seed_base: u64,
    per_class: u32,
    command: &str,
) -> Result<Vec<(PathBuf, Scene)>> {
    if !(1..=99).contains(&per_class) {
        anyhow::bail!(
            "--per-class {per_class}: expected 1 to 99 (class c, scene i gets seed seed-base + 100 c + i)"
        );
    }
    seed_base.checked_add(299).with_context(|| {
        format!("--seed-base {seed_base}: too large (seeds run to seed-base + 299)")
    })?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let ws = config.workspace.bounds;
    let mut written = Vec::new();
    for (d, &density) in kind.densities().iter().enumerate() {
        for i in 0..per_class as u64 {
            let seed = seed_base + 100 * d as u64 + i;
            let file_name = format!("{}-{:02}", density.name(), i + 1);
            let name = match kind {
                SuiteKind::Paper | SuiteKind::Packed => file_name.clone(),
                _ => format!("{}-{file_name}", kind.name()),
            };
            let scene = generate_kind(config, kind, density, seed, &name)
                .with_context(|| format!("{} suite, seed {seed}", kind.name()))?;
            let path = out.join(format!("{file_name}.toml"));
            let comment = format!(
                "qpick {} suite: {} scene, seed {seed}, generated by `{command}` ({} objects, settled)",
                kind.name(),
                density.name(),
                scene.objects.len()
            );
            std::fs::write(&path, to_toml(&scene, &comment))
                .with_context(|| format!("cannot write {}", path.display()))?;
            // The written file must read back through the simulator's own loader.
            let back = Scene::load(&path).map_err(|e| anyhow::anyhow!("{e}"))?;
            if back.objects.is_empty() {
                anyhow::bail!("{}: every object left the workspace", path.display());
            }
            for (k, o) in back.objects.iter().enumerate() {
                let [x, y, _] = o.position_m;
                if !ws.contains_xy(x, y) {
                    anyhow::bail!(
                        "{}: object #{} ({}) at ({x:.4}, {y:.4}) starts outside the workspace",
                        path.display(),
                        k + 1,
                        o.shape.name()
                    );
                }
            }
            written.push((path, back));
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seed(kind: SuiteKind, density: Density, i: u64) -> u64 {
        let d = Density::ALL.iter().position(|&x| x == density).unwrap_or(0) as u64;
        kind.default_seed_base() + 100 * d + i
    }

    fn tipped(o: &SceneObject) -> bool {
        is_tipped(o, 0.3)
    }

    #[test]
    fn flat_and_tilted_scenes_keep_their_class() {
        let cfg = Config::default();
        let ws = cfg.workspace.bounds;
        for kind in [SuiteKind::Flat, SuiteKind::Tilted] {
            for density in Density::ALL {
                for i in 0..2 {
                    let s = seed(kind, density, i);
                    let scene = generate_kind(&cfg, kind, density, s, "t").unwrap();
                    let n = scene.objects.len();
                    let what = format!("{} {} seed {s}: {n} objects", kind.name(), density.name());
                    match density {
                        Density::Sparse => {
                            assert!((6..=7).contains(&n), "{what}");
                            assert!(min_clearance(&scene) > TOUCH_GAP_M, "{what} touch");
                        }
                        Density::Medium => {
                            assert!((9..=10).contains(&n), "{what}");
                            assert!(is_one_cluster(&scene, TOUCH_GAP_M), "{what} apart");
                        }
                        Density::Dense => {
                            assert!((15..=DENSE_PILE_OBJECTS).contains(&n), "{what}")
                        }
                        Density::Packed => unreachable!("not a class of {}", kind.name()),
                    }
                    for o in &scene.objects {
                        assert!(ws.contains_xy(o.position_m[0], o.position_m[1]), "{what}");
                    }
                    scene.check_spawn(&what).unwrap();
                    if kind == SuiteKind::Flat && density != Density::Dense {
                        assert!(!scene.objects.iter().any(tipped), "{what}: {scene:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_seed_always_gives_the_same_scene() {
        let cfg = Config::default();
        for (kind, density) in [
            (SuiteKind::Flat, Density::Medium),
            (SuiteKind::Tilted, Density::Sparse),
            (SuiteKind::Tilted, Density::Medium),
        ] {
            let s = seed(kind, density, 0);
            let a = generate_kind(&cfg, kind, density, s, "a").unwrap();
            let b = generate_kind(&cfg, kind, density, s, "a").unwrap();
            assert_eq!(a, b, "{} {}", kind.name(), density.name());
            let c = generate_kind(&cfg, kind, density, s + 1, "a").unwrap();
            assert_ne!(a, c, "{} {}", kind.name(), density.name());
        }
    }

    #[test]
    fn tilted_scenes_have_blocks_at_non_zero_roll_or_pitch() {
        let cfg = Config::default();
        for density in [Density::Sparse, Density::Medium] {
            let s = seed(SuiteKind::Tilted, density, 0);
            let scene = generate_kind(&cfg, SuiteKind::Tilted, density, s, "t").unwrap();
            let n = scene.objects.iter().filter(|o| tipped(o)).count();
            assert!(
                n >= 1,
                "{}: none of {} tipped",
                density.name(),
                scene.objects.len()
            );
        }
    }

    /// Groups of objects joined through gaps of at most `gap_m`.
    fn clusters(scene: &Scene, gap_m: f64) -> usize {
        let o = &scene.objects;
        let mut group: Vec<Option<usize>> = vec![None; o.len()];
        let mut groups = 0;
        for start in 0..o.len() {
            if group[start].is_some() {
                continue;
            }
            group[start] = Some(groups);
            let mut stack = vec![start];
            while let Some(a) = stack.pop() {
                for b in 0..o.len() {
                    if group[b].is_none() && o[a].clearance(&o[b]) <= gap_m {
                        group[b] = Some(groups);
                        stack.push(b);
                    }
                }
            }
            groups += 1;
        }
        groups
    }

    #[test]
    fn packed_scenes_are_deterministic_clusters_of_blocks_touching_and_not_overlapping() {
        let cfg = Config::default();
        let ws = cfg.workspace.bounds;
        for i in 0..2 {
            let s = seed(SuiteKind::Packed, Density::Packed, i);
            let scene = generate_kind(&cfg, SuiteKind::Packed, Density::Packed, s, "p").unwrap();
            let n = scene.objects.len();
            let what = format!("packed seed {s}: {n} objects");
            assert!(PACKED_OBJECTS.contains(&n), "{what}");
            // Deterministic from the seed.
            let again = generate_kind(&cfg, SuiteKind::Packed, Density::Packed, s, "p").unwrap();
            assert_eq!(scene, again, "{what}");
            // No interpenetration (settled contacts sink well under a millimetre).
            for p in scene.spawn_penetrations() {
                assert!(p.depth_m() < 0.0005, "{what}: {p:?}");
            }
            scene.check_spawn(&what).unwrap();
            // Pressed together: (at least most) blocks within 1 mm of a neighbour.
            let touching = touching_count(&scene, PACKED_TOUCH_M);
            assert!(
                touching * 10 >= n * 9,
                "{what}: {touching} touch a neighbour"
            );
            // 2–4 separate clusters, flat, inside the workspace with a margin.
            let k = clusters(&scene, 0.005);
            assert!(packed::CLUSTERS.contains(&k), "{what}: {k} clusters");
            for o in &scene.objects {
                assert!(!is_tipped(o, 0.05), "{what}: {o:?}");
                assert!(
                    packed::footprint_inside(&cfg.workspace.bounds, o, 0.01),
                    "{what}: {o:?}"
                );
                assert!(ws.contains_xy(o.position_m[0], o.position_m[1]), "{what}");
            }
        }
        let a = generate_kind(
            &cfg,
            SuiteKind::Packed,
            Density::Packed,
            PACKED_SEED_BASE,
            "p",
        );
        let b = generate_kind(
            &cfg,
            SuiteKind::Packed,
            Density::Packed,
            PACKED_SEED_BASE + 2,
            "p",
        );
        assert_ne!(a.unwrap(), b.unwrap());
    }

    #[test]
    fn a_packed_cluster_is_rows_of_blocks_pressed_together_without_overlap() {
        let mut rng = StdRng::seed_from_u64(7);
        for m in packed::CLUSTER_BLOCKS {
            for _ in 0..5 {
                let c = packed::cluster(m, &mut rng);
                let scene = Scene {
                    name: None,
                    objects: packed::place_cluster(
                        &c,
                        0.5,
                        0.0,
                        rng.random_range(0.0..std::f64::consts::TAU),
                    ),
                };
                assert_eq!(scene.objects.len(), m);
                assert!(scene.spawn_penetrations().is_empty(), "{scene:?}");
                assert_eq!(
                    touching_count(&scene, 2.0 * packed::ROW_GAP_M),
                    m,
                    "{scene:?}"
                );
                assert!(is_one_cluster(&scene, 2.0 * packed::ROW_GAP_M), "{scene:?}");
            }
        }
    }

    #[test]
    fn the_suite_writer_names_files_and_records_seed_and_command() {
        let cfg = Config::default();
        let dir = std::env::temp_dir().join(format!("qpick-suite-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let written =
            generate_suite(&cfg, SuiteKind::Flat, &dir, 4_242_000, 1, "qpick sim x").unwrap();
        let names: Vec<String> = written
            .iter()
            .filter_map(|(p, _)| p.file_name().map(|n| n.to_string_lossy().to_string()))
            .collect();
        assert_eq!(names, ["sparse-01.toml", "medium-01.toml", "dense-01.toml"]);
        let text = std::fs::read_to_string(dir.join("medium-01.toml")).unwrap();
        let header = text.lines().next().unwrap_or_default();
        assert!(
            header.contains("seed 4242100") && header.contains("`qpick sim x`"),
            "{header}"
        );
        // The packed suite: one class, its scenes named after it.
        let packed = dir.join("packed");
        let written = generate_suite(&cfg, SuiteKind::Packed, &packed, 4_343_000, 1, "q").unwrap();
        assert_eq!(written.len(), 1);
        assert!(
            written[0].0.ends_with("packed-01.toml"),
            "{:?}",
            written[0].0
        );
        assert_eq!(written[0].1.name.as_deref(), Some("packed-01"));
        assert_eq!(crate::eval_summary::scene_class("packed-01"), "packed");
        let e = generate_suite(&cfg, SuiteKind::Flat, &dir, 1, 0, "x").unwrap_err();
        assert!(e.to_string().contains("--per-class 0"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
