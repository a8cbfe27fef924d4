//! VPG's block set: 8 shapes, 10 colours, wooden-toy material.

use rapier3d::prelude::*;

/// The 8 block shapes, named as in scene files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShapeKind {
    Cube,
    Brick,
    Plank,
    Pillar,
    Slab,
    Cylinder,
    Prism,
    HalfDisc,
}

/// The 10 block colours (RGB).
pub const COLORS: [[u8; 3]; 10] = [
    [78, 121, 167],
    [89, 161, 79],
    [156, 117, 95],
    [242, 142, 43],
    [237, 201, 72],
    [186, 176, 172],
    [255, 87, 89],
    [176, 122, 161],
    [118, 183, 178],
    [255, 157, 167],
];

/// Edge rounding of the convex-hull shapes (prism, half-disc): sharp hulls jitter.
const HULL_BORDER_M: f32 = 0.001;
/// Side facets of the cylinder's hull.
const CYLINDER_FACETS: usize = 32;

impl ShapeKind {
    pub const ALL: [ShapeKind; 8] = [
        ShapeKind::Cube,
        ShapeKind::Brick,
        ShapeKind::Plank,
        ShapeKind::Pillar,
        ShapeKind::Slab,
        ShapeKind::Cylinder,
        ShapeKind::Prism,
        ShapeKind::HalfDisc,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Cube => "cube",
            ShapeKind::Brick => "brick",
            ShapeKind::Plank => "plank",
            ShapeKind::Pillar => "pillar",
            ShapeKind::Slab => "slab",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Prism => "prism",
            ShapeKind::HalfDisc => "half-disc",
        }
    }

    pub fn from_name(name: &str) -> Option<ShapeKind> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Bounding-box size (x, y, z) in the object's frame at scale 1 (m). Cylinder: ⌀ × ⌀ × h;
    /// prism: base × depth × height; half-disc: ⌀ × radius × thickness.
    pub fn size_m(self) -> [f64; 3] {
        match self {
            ShapeKind::Cube => [0.05, 0.05, 0.05],
            ShapeKind::Brick => [0.10, 0.05, 0.05],
            ShapeKind::Plank => [0.10, 0.05, 0.025],
            ShapeKind::Pillar => [0.05, 0.05, 0.10],
            ShapeKind::Slab => [0.05, 0.05, 0.025],
            ShapeKind::Cylinder => [0.045, 0.045, 0.05],
            ShapeKind::Prism => [0.093, 0.05, 0.049],
            ShapeKind::HalfDisc => [0.061, 0.0305, 0.025],
        }
    }

    /// The collision shape and its pose in the object's frame. The object frame is centred on
    /// the bounding box with z along the height (cylinder axis, prism apex, half-disc thickness).
    pub fn collider_shape(self, scale: f64) -> (SharedShape, Pose) {
        let [sx, sy, sz] = self.size_m().map(|v| (v * scale) as f32);
        let (hx, hy, hz) = (sx / 2.0, sy / 2.0, sz / 2.0);
        let b = HULL_BORDER_M * scale as f32;
        match self {
            ShapeKind::Cube
            | ShapeKind::Brick
            | ShapeKind::Plank
            | ShapeKind::Pillar
            | ShapeKind::Slab => (SharedShape::cuboid(hx, hy, hz), Pose::IDENTITY),
            ShapeKind::Cylinder => {
                // A rounded 32-sided prism: rapier's exact cylinder rolls on its own on a flat
                // table (the solver feeds it energy); facets give it a wooden block's rest.
                let r = hx - b;
                let mut pts = Vec::new();
                for z in [-(hz - b), hz - b] {
                    for k in 0..CYLINDER_FACETS {
                        let t = std::f32::consts::TAU * k as f32 / CYLINDER_FACETS as f32;
                        pts.push(Vector::new(r * t.cos(), r * t.sin(), z));
                    }
                }
                (hull(&pts, b, hx, hy, hz), Pose::IDENTITY)
            }
            ShapeKind::Prism => {
                let (ix, iy, iz) = (hx - b, hy - b, hz - b);
                let mut pts = Vec::new();
                for y in [-iy, iy] {
                    pts.push(Vector::new(-ix, y, -iz));
                    pts.push(Vector::new(ix, y, -iz));
                    pts.push(Vector::new(0.0, y, iz));
                }
                (hull(&pts, b, hx, hy, hz), Pose::IDENTITY)
            }
            ShapeKind::HalfDisc => {
                let r = hx - b;
                let mut pts = Vec::new();
                for z in [-(hz - b), hz - b] {
                    for k in 0..=24 {
                        let t = std::f32::consts::PI * k as f32 / 24.0;
                        // Flat side on y = −hy, arc toward +y.
                        pts.push(Vector::new(r * t.cos(), r * t.sin() - hy + b, z));
                    }
                }
                (hull(&pts, b, hx, hy, hz), Pose::IDENTITY)
            }
        }
    }
}

fn hull(points: &[Vector], border: f32, hx: f32, hy: f32, hz: f32) -> SharedShape {
    SharedShape::round_convex_hull(points, border)
        .unwrap_or_else(|| SharedShape::cuboid(hx, hy, hz))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for k in ShapeKind::ALL {
            assert_eq!(ShapeKind::from_name(k.name()), Some(k));
        }
        assert_eq!(ShapeKind::from_name("sphere"), None);
    }

    #[test]
    fn shapes_fill_their_bounding_boxes() {
        for k in ShapeKind::ALL {
            let (shape, pose) = k.collider_shape(1.0);
            let aabb = shape.compute_aabb(&pose);
            let ext = aabb.maxs - aabb.mins;
            let size = k.size_m();
            for i in 0..3 {
                assert!(
                    (ext[i] as f64 - size[i]).abs() < 1.5e-3,
                    "{} axis {i}: {} vs {}",
                    k.name(),
                    ext[i],
                    size[i]
                );
                let centre = (aabb.maxs[i] + aabb.mins[i]) / 2.0;
                assert!(centre.abs() < 1e-3, "{} centred", k.name());
            }
        }
    }
}
