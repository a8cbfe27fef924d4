//! Scene files (TOML), validated with errors that name the file, the object index and the field.
//!
//! ```toml
//! name = "sparse-01"              # optional
//! [[object]]
//! shape = "cube"                  # one of the 8 names
//! position = [0.50, 0.05, 0.07]   # m, world frame
//! orientation = [0.0, 0.0, 0.3]   # roll, pitch, yaw in rad
//! color = [78, 121, 167]          # optional, 0-255
//! scale = 1.0                     # optional
//! ```
//!
//! [`Scene::load`] also refuses a file whose objects interpenetrate at spawn (or sink into the
//! table) by more than [`SPAWN_PENETRATION_TOL_M`]: the physics would push them apart
//! explosively. [`Scene::parse`] only parses.

use std::path::Path;

use nalgebra::UnitQuaternion;
use rapier3d::parry::bounding_volume::BoundingVolume;
use rapier3d::parry::query;
use rapier3d::prelude::{Pose, Rotation, SharedShape, Vector};

use crate::objects::{ShapeKind, COLORS};
use crate::world::{TABLE_X_M, TABLE_Y_M};

/// Highest object position a scene may ask for (m above the table).
pub const MAX_SCENE_HEIGHT_M: f64 = 1.0;
/// Allowed object scale range.
pub const SCALE_RANGE: (f64, f64) = (0.2, 3.0);
/// Deepest interpenetration a scene may have at spawn (m), between two objects or between an
/// object and the table top (z = 0). Settled scenes touch, and resting contacts sink a fraction
/// of a millimetre into each other; more than this is an overlap the solver resolves violently.
pub const SPAWN_PENETRATION_TOL_M: f64 = 0.003;

/// One object of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    pub shape: ShapeKind,
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw (rad): R = Rz(yaw)·Ry(pitch)·Rx(roll).
    pub orientation_rpy: [f64; 3],
    pub color: [u8; 3],
    pub scale: f64,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    pub name: Option<String>,
    pub objects: Vec<SceneObject>,
}

/// An interpenetration of a scene's objects at their spawn poses (indices 0-based).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpawnPenetration {
    /// Objects `a` < `b` sink `depth_m` into each other.
    Objects { a: usize, b: usize, depth_m: f64 },
    /// Object `index`'s lowest point is `depth_m` below the table top.
    Table { index: usize, depth_m: f64 },
}

impl SpawnPenetration {
    pub fn depth_m(&self) -> f64 {
        match *self {
            SpawnPenetration::Objects { depth_m, .. } | SpawnPenetration::Table { depth_m, .. } => {
                depth_m
            }
        }
    }
}

/// Why a scene file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {}`{field}`: {message}", match .index { Some(i) => format!("object {i}: "), None => String::new() })]
pub struct SceneError {
    pub file: String,
    /// Index of the offending `[[object]]` (0-based), if the error is in one.
    pub index: Option<usize>,
    pub field: String,
    pub message: String,
}

fn type_name(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a float",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a datetime",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

impl Scene {
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: file.clone(),
            index: None,
            field: "file".into(),
            message: format!("cannot read: {e}"),
        })?;
        let scene = Self::parse(&text, &file)?;
        scene.check_spawn(&file)?;
        Ok(scene)
    }

    /// Every interpenetration of the objects at their spawn poses (the collider shapes
    /// [`crate::world::SimWorld::add_object`] builds, before it raises anything), in file order:
    /// for each object, the table first, then each earlier object.
    pub fn spawn_penetrations(&self) -> Vec<SpawnPenetration> {
        let colliders: Vec<(SharedShape, Pose)> =
            self.objects.iter().map(|o| o.spawn_collider()).collect();
        let mut out = Vec::new();
        for (b, (shape_b, pose_b)) in colliders.iter().enumerate() {
            let aabb_b = shape_b.compute_aabb(pose_b);
            let lowest = aabb_b.mins.z as f64;
            if lowest < 0.0 {
                out.push(SpawnPenetration::Table {
                    index: b,
                    depth_m: -lowest,
                });
            }
            for (a, (shape_a, pose_a)) in colliders.iter().enumerate().take(b) {
                let aabb_a = shape_a.compute_aabb(pose_a);
                if !aabb_a.intersects(&aabb_b) {
                    continue;
                }
                let depth = penetration_depth(shape_a.as_ref(), pose_a, shape_b.as_ref(), pose_b);
                if depth > 0.0 {
                    out.push(SpawnPenetration::Objects {
                        a,
                        b,
                        depth_m: depth,
                    });
                }
            }
        }
        out
    }

    /// Refuses the scene if two objects interpenetrate, or one sinks into the table, by more
    /// than [`SPAWN_PENETRATION_TOL_M`]; `file` names it in the error. The error names the
    /// objects by their 1-based place in the file (`#1` is the first `[[object]]`).
    pub fn check_spawn(&self, file: &str) -> Result<(), SceneError> {
        let tol_mm = SPAWN_PENETRATION_TOL_M * 1e3;
        let Some(p) = self
            .spawn_penetrations()
            .into_iter()
            .find(|p| p.depth_m() > SPAWN_PENETRATION_TOL_M)
        else {
            return Ok(());
        };
        let describe = |i: usize| format!("#{} ({})", i + 1, self.objects[i].shape.name());
        let message = match p {
            SpawnPenetration::Objects { a, b, depth_m } => format!(
                "objects {} and {} (numbered from 1 in file order) interpenetrate by {:.1} mm at \
                 spawn; expected at most {tol_mm:.1} mm (objects may touch but not overlap: move \
                 them apart or raise the upper one)",
                describe(a),
                describe(b),
                depth_m * 1e3
            ),
            SpawnPenetration::Table { index, depth_m } => format!(
                "object {} (numbered from 1 in file order) penetrates the table by {:.1} mm at \
                 spawn (its lowest point is at z = {:.4} m); expected its lowest point at z >= \
                 -{tol_mm:.1} mm: raise it to z = {:.4} m",
                describe(index),
                depth_m * 1e3,
                -depth_m,
                self.objects[index].position_m[2] + depth_m
            ),
        };
        Err(SceneError {
            file: file.to_string(),
            index: None,
            field: "position".into(),
            message,
        })
    }

    /// Parses scene text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Scene, SceneError> {
        let err = |index: Option<usize>, field: &str, message: String| SceneError {
            file: file.to_string(),
            index,
            field: field.to_string(),
            message,
        };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            err(None, "toml", e.to_string().trim_end().replace('\n', " "))
        })?;
        let mut scene = Scene::default();
        for (key, value) in &table {
            match key.as_str() {
                "name" => match value {
                    toml::Value::String(s) => scene.name = Some(s.clone()),
                    other => {
                        return Err(err(
                            None,
                            "name",
                            format!("expected a string, found {}", type_name(other)),
                        ))
                    }
                },
                "object" => {}
                other => {
                    return Err(err(
                        None,
                        other,
                        "unknown key (expected `name` or `[[object]]`)".into(),
                    ))
                }
            }
        }
        let objects = match table.get("object") {
            None => {
                return Err(err(
                    None,
                    "object",
                    "no objects: add `[[object]]` tables".into(),
                ))
            }
            Some(toml::Value::Array(a)) => a,
            Some(other) => {
                return Err(err(
                    None,
                    "object",
                    format!(
                        "expected an array of tables `[[object]]`, found {}",
                        type_name(other)
                    ),
                ))
            }
        };
        if objects.is_empty() {
            return Err(err(
                None,
                "object",
                "no objects: add `[[object]]` tables".into(),
            ));
        }
        for (i, value) in objects.iter().enumerate() {
            let Some(obj) = value.as_table() else {
                return Err(err(
                    Some(i),
                    "object",
                    format!("expected a table, found {}", type_name(value)),
                ));
            };
            scene.objects.push(parse_object(obj, i, &err)?);
        }
        Ok(scene)
    }
}

impl SceneObject {
    /// A block at scale 1 lying flat on the table (1 mm above it) at (x, y) and `yaw`.
    pub fn lying_flat(shape: ShapeKind, color: [u8; 3], x: f64, y: f64, yaw: f64) -> Self {
        Self {
            shape,
            position_m: [x, y, shape.size_m()[2] / 2.0 + 0.001],
            orientation_rpy: [0.0, 0.0, yaw],
            color,
            scale: 1.0,
        }
    }

    /// The collider shape and its world pose at spawn, exactly as
    /// [`crate::world::SimWorld::add_object`] builds them from this object.
    pub fn spawn_collider(&self) -> (SharedShape, Pose) {
        let (shape, local) = self.shape.collider_shape(self.scale);
        let [roll, pitch, yaw] = self.orientation_rpy;
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let q = q.quaternion();
        let [x, y, z] = self.position_m.map(|v| v as f32);
        let body = Pose::from_parts(
            Vector::new(x, y, z),
            Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
        );
        (shape, body * local)
    }

    /// Gap between this object's and `other`'s colliders at their spawn poses (m); 0 where they
    /// touch or interpenetrate.
    pub fn clearance(&self, other: &SceneObject) -> f64 {
        let (sa, pa) = self.spawn_collider();
        let (sb, pb) = other.spawn_collider();
        match query::distance(&pa, sa.as_ref(), &pb, sb.as_ref()) {
            Ok(d) => (d.distance as f64).max(0.0),
            // Every block shape is convex; were one not, call it touching (the safe answer).
            Err(_) => 0.0,
        }
    }
}

/// How deep two convex shapes sink into each other (m; 0 when apart or touching). EPA gives the
/// exact depth; where it gives up on a degenerate overlap, the shortest of the six axis-aligned
/// pushes that separates them (never shallower than the true depth).
fn penetration_depth(
    sa: &dyn rapier3d::parry::shape::Shape,
    pa: &Pose,
    sb: &dyn rapier3d::parry::shape::Shape,
    pb: &Pose,
) -> f64 {
    if let Ok(Some(c)) = query::contact(pa, sa, pb, sb, 0.0) {
        return (-c.dist as f64).max(0.0);
    }
    let overlaps = |pb: &Pose| {
        query::intersection_test(pa, sa, pb, sb)
            .map(|r| r.intersecting)
            .unwrap_or(false)
    };
    if !overlaps(pb) {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for dir in [
        Vector::X,
        Vector::NEG_X,
        Vector::Y,
        Vector::NEG_Y,
        Vector::Z,
        Vector::NEG_Z,
    ] {
        let moved = |d: f32| Pose::from_parts(pb.translation + dir * d, pb.rotation);
        let (mut lo, mut hi) = (0.0f32, 0.5f32);
        if overlaps(&moved(hi)) {
            continue;
        }
        for _ in 0..30 {
            let mid = (lo + hi) / 2.0;
            if overlaps(&moved(mid)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        best = best.min(hi as f64);
    }
    best
}

fn parse_object(
    obj: &toml::Table,
    i: usize,
    err: &dyn Fn(Option<usize>, &str, String) -> SceneError,
) -> Result<SceneObject, SceneError> {
    let e = |field: &str, message: String| err(Some(i), field, message);
    for key in obj.keys() {
        if !["shape", "position", "orientation", "color", "scale"].contains(&key.as_str()) {
            return Err(e(
                key,
                "unknown field (expected shape, position, orientation, color, scale)".into(),
            ));
        }
    }
    let names: Vec<&str> = ShapeKind::ALL.iter().map(|k| k.name()).collect();
    let shape = match obj.get("shape") {
        None => return Err(e("shape", "missing".into())),
        Some(toml::Value::String(s)) => ShapeKind::from_name(s).ok_or_else(|| {
            e(
                "shape",
                format!("unknown shape {s:?} (expected one of {})", names.join(", ")),
            )
        })?,
        Some(other) => {
            return Err(e(
                "shape",
                format!("expected a string, found {}", type_name(other)),
            ))
        }
    };
    let triple = |field: &str, required: bool| -> Result<Option<[f64; 3]>, SceneError> {
        let Some(v) = obj.get(field) else {
            return if required {
                Err(e(field, "missing".into()))
            } else {
                Ok(None)
            };
        };
        let arr = v.as_array().ok_or_else(|| {
            e(
                field,
                format!("expected an array of 3 numbers, found {}", type_name(v)),
            )
        })?;
        if arr.len() != 3 {
            return Err(e(
                field,
                format!(
                    "expected an array of 3 numbers, found {} elements",
                    arr.len()
                ),
            ));
        }
        let mut out = [0.0; 3];
        for (k, item) in arr.iter().enumerate() {
            let n = number(item).ok_or_else(|| {
                e(
                    field,
                    format!("element {k}: expected a number, found {}", type_name(item)),
                )
            })?;
            if !n.is_finite() {
                return Err(e(field, format!("element {k}: {n} is not finite")));
            }
            out[k] = n;
        }
        Ok(Some(out))
    };
    let position = triple("position", true)?.unwrap_or_default();
    let on_table = position[0] >= TABLE_X_M.0
        && position[0] <= TABLE_X_M.1
        && position[1] >= TABLE_Y_M.0
        && position[1] <= TABLE_Y_M.1
        && position[2] >= 0.0
        && position[2] <= MAX_SCENE_HEIGHT_M;
    if !on_table {
        return Err(e(
            "position",
            format!(
                "{position:?} is off the table (x in [{}, {}], y in [{}, {}], z in [0, {}] m)",
                TABLE_X_M.0, TABLE_X_M.1, TABLE_Y_M.0, TABLE_Y_M.1, MAX_SCENE_HEIGHT_M
            ),
        ));
    }
    let orientation = triple("orientation", false)?.unwrap_or_default();
    let color = match obj.get("color") {
        None => COLORS[i % COLORS.len()],
        Some(v) => {
            let arr = v
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| e("color", format!("expected [r, g, b], found {v}")))?;
            let mut c = [0u8; 3];
            for (k, item) in arr.iter().enumerate() {
                c[k] = item
                    .as_integer()
                    .and_then(|n| u8::try_from(n).ok())
                    .ok_or_else(|| {
                        e(
                            "color",
                            format!("element {k}: expected an integer 0-255, found {item}"),
                        )
                    })?;
            }
            c
        }
    };
    let scale = match obj.get("scale") {
        None => 1.0,
        Some(v) => {
            let s = number(v).ok_or_else(|| {
                e(
                    "scale",
                    format!("expected a number, found {}", type_name(v)),
                )
            })?;
            if !(s >= SCALE_RANGE.0 && s <= SCALE_RANGE.1) {
                return Err(e(
                    "scale",
                    format!("{s} is outside [{}, {}]", SCALE_RANGE.0, SCALE_RANGE.1),
                ));
            }
            s
        }
    };
    Ok(SceneObject {
        shape,
        position_m: position,
        orientation_rpy: orientation,
        color,
        scale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_format() {
        let s = Scene::parse(
            "name = \"sparse-01\"\n[[object]]\nshape = \"cube\"\nposition = [0.50, 0.05, 0.07]\norientation = [0.0, 0.0, 0.3]\ncolor = [78, 121, 167]\nscale = 1.0\n[[object]]\nshape = \"half-disc\"\nposition = [0.4, 0, 0]\n",
            "a.toml",
        )
        .unwrap();
        assert_eq!(s.name.as_deref(), Some("sparse-01"));
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.objects[0].shape, ShapeKind::Cube);
        assert_eq!(s.objects[0].orientation_rpy, [0.0, 0.0, 0.3]);
        assert_eq!(s.objects[1].shape, ShapeKind::HalfDisc);
        assert_eq!(s.objects[1].color, COLORS[1]);
        assert_eq!(s.objects[1].scale, 1.0);
    }

    #[test]
    fn error_names_file_index_field() {
        let e = Scene::parse(
            "[[object]]\nshape = \"cube\"\nposition = [0.5, 0, 0.1]\n[[object]]\nshape = \"cube\"\nposition = [0.5, \"x\", 0.1]\n",
            "b.toml",
        )
        .unwrap_err();
        assert_eq!(e.index, Some(1));
        assert_eq!(e.field, "position");
        let msg = e.to_string();
        assert!(msg.starts_with("b.toml: object 1: `position`"), "{msg}");
    }

    const TWO_CUBES_SAME_PLACE: &str = "[[object]]\nshape = \"slab\"\nposition = [0.4, 0.1, 0.0125]\n[[object]]\nshape = \"cube\"\nposition = [0.5, 0, 0.025]\n[[object]]\nshape = \"cube\"\nposition = [0.5, 0, 0.025]\n";

    #[test]
    fn two_cubes_at_the_same_place_are_refused_naming_both() {
        let scene = Scene::parse(TWO_CUBES_SAME_PLACE, "two.toml").unwrap();
        let e = scene.check_spawn("two.toml").unwrap_err();
        assert_eq!(e.index, None);
        assert_eq!(e.field, "position");
        let msg = e.to_string();
        assert!(msg.starts_with("two.toml: `position`: "), "{msg}");
        assert!(
            msg.contains("objects #2 (cube) and #3 (cube) (numbered from 1 in file order)"),
            "{msg}"
        );
        assert!(msg.contains("interpenetrate by 50.0 mm"), "{msg}");
        assert!(msg.contains("expected at most 3.0 mm"), "{msg}");
    }

    #[test]
    fn load_applies_the_spawn_check() {
        let dir = std::env::temp_dir().join(format!("qpick-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("overlap.toml");
        std::fs::write(&path, TWO_CUBES_SAME_PLACE).unwrap();
        let e = Scene::load(&path).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains("#2 (cube) and #3 (cube)"), "{msg}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_object_sunk_into_the_table_is_refused() {
        let scene = Scene::parse(
            "[[object]]\nshape = \"cube\"\nposition = [0.5, 0, 0.025]\n[[object]]\nshape = \"brick\"\nposition = [0.5, 0.2, 0.01]\norientation = [0.0, 0.0, 0.7]\n",
            "sunk.toml",
        )
        .unwrap();
        let msg = scene.check_spawn("sunk.toml").unwrap_err().to_string();
        assert!(
            msg.contains(
                "object #2 (brick) (numbered from 1 in file order) penetrates the table by 15.0 mm"
            ),
            "{msg}"
        );
        assert!(msg.contains("raise it to z = 0.0250 m"), "{msg}");
    }

    #[test]
    fn touching_and_slightly_sunk_objects_pass() {
        // A cube sunk 1.5 mm into a plank, the plank 2 mm into the table, a second cube 1 mm
        // into the plank's end: contacts of a settled scene, not overlaps.
        let scene = Scene::parse(
            "[[object]]\nshape = \"plank\"\nposition = [0.5, 0, 0.0105]\n[[object]]\nshape = \"cube\"\nposition = [0.5, 0, 0.0465]\norientation = [0.0, 0.0, 0.785]\n[[object]]\nshape = \"cube\"\nposition = [0.574, 0, 0.025]\n",
            "touch.toml",
        )
        .unwrap();
        scene.check_spawn("touch.toml").unwrap();
        let p = scene.spawn_penetrations();
        assert!(
            p.iter()
                .any(|p| matches!(p, SpawnPenetration::Objects { a: 0, b: 1, .. })),
            "{p:?}"
        );
        assert_eq!(p.len(), 3, "{p:?}");
        assert!(p.iter().all(|p| p.depth_m() < 0.0025), "{p:?}");
    }

    #[test]
    fn every_pair_of_shapes_gets_a_depth_when_overlapping() {
        for a in ShapeKind::ALL {
            for b in ShapeKind::ALL {
                let obj = |shape, x: f64, yaw: f64| SceneObject {
                    shape,
                    position_m: [x, 0.0, 0.06],
                    orientation_rpy: [0.3, 0.2, yaw],
                    color: COLORS[0],
                    scale: 1.0,
                };
                let scene = Scene {
                    name: None,
                    objects: vec![obj(a, 0.5, 0.0), obj(b, 0.51, 0.4)],
                };
                let p = scene.spawn_penetrations();
                assert!(
                    p.iter().any(|p| p.depth_m() > 0.01),
                    "{} / {}: {p:?}",
                    a.name(),
                    b.name()
                );
            }
        }
    }

    fn toml_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                toml_files(&path, out);
            } else if path.extension().is_some_and(|e| e == "toml") {
                out.push(path);
            }
        }
    }

    #[test]
    fn every_shipped_scene_passes_the_spawn_check() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
        let mut files = Vec::new();
        toml_files(&root, &mut files);
        assert!(files.len() >= 12, "{} scene files", files.len());
        for path in files {
            if let Err(e) = Scene::load(&path) {
                panic!("{e}");
            }
        }
    }
}
