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

use std::path::Path;

use crate::objects::{ShapeKind, COLORS};
use crate::world::{TABLE_X_M, TABLE_Y_M};

/// Highest object position a scene may ask for (m above the table).
pub const MAX_SCENE_HEIGHT_M: f64 = 1.0;
/// Allowed object scale range.
pub const SCALE_RANGE: (f64, f64) = (0.2, 3.0);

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
        Self::parse(&text, &file)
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
}
