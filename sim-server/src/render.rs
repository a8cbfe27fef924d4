//! RGB-D camera: a CPU z-buffer rasteriser over the colliders' triangle meshes.
//!
//! * Optical frame z forward, x right, y down; pinhole intrinsics `fx, fy, cx, cy` in pixels.
//!   Pixel `(u, v)` samples the ray through image point `(u, v)`: integer coordinates are pixel
//!   centres (OpenCV convention), which is what a back-projection `x = (u − cx)/fx · z` expects.
//! * Depth is metres along the optical axis (camera-frame z), 0.0 where nothing was hit or the
//!   surface lies outside `[near_m, far_m]`. Depth comes from the exact plane of each triangle
//!   (1/z is affine in screen space), so a planar face is rendered without interpolation error.
//! * Triangles are clipped in camera space against the near and far planes and a guard band
//!   around the image, so geometry crossing the near plane is cut, not dropped.
//! * Coverage uses 8-bit sub-pixel fixed point with a tie-breaking rule: triangles that share an
//!   edge neither overlap nor leave cracks. Back faces are culled: meshes are closed and wound
//!   counter-clockwise seen from outside ([`mesh_from_shape`] guarantees it; open surfaces are
//!   emitted with both windings).
//! * Shading: Lambert with one fixed light from above (world frame) plus ambient, flat per
//!   triangle. Background black. Optional Gaussian depth and colour noise on hit pixels, from a
//!   seeded RNG ([`Renderer::set_noise_seed`]).

use ipc_types::config::CameraConfig;
use rand::rngs::SmallRng;
use rand::{RngCore, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rapier3d::math::{Pose, Vector};
use rapier3d::parry::shape::{Shape, SupportMap, TypedShape};

/// A triangle mesh in the frame of its collider, with one flat colour.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderMesh {
    pub vertices: Vec<[f32; 3]>,
    /// Counter-clockwise seen from outside (back faces are culled).
    pub indices: Vec<[u32; 3]>,
    pub color: [u8; 3],
}

/// One mesh placed in the world, e.g. `pose: *collider.position()`.
#[derive(Debug, Clone, Copy)]
pub struct RenderInstance<'a> {
    pub mesh: &'a RenderMesh,
    pub pose: Pose,
}

/// Segments around a cylinder or cone (sagitta 0.05 mm at 22.5 mm radius).
const ROUND_SUBDIV: u32 = 48;
/// Ball and capsule tessellation (around, pole to pole).
const BALL_THETA: u32 = 32;
const BALL_PHI: u32 = 16;

/// The triangle mesh of a collider shape in the collider's local frame, or `None` for shapes
/// without a finite surface (half-space, segment, polyline) and custom shapes.
///
/// Covers cuboid, round cuboid, cylinder, round cylinder, cone, round cone, convex polyhedron,
/// round convex polyhedron, capsule, ball, triangle, trimesh, heightfield, voxels and compounds
/// of those. Rounded shapes are meshed exactly on their surface (inner support point + border
/// radius along a dense set of directions).
pub fn mesh_from_shape(shape: &dyn Shape, color: [u8; 3]) -> Option<RenderMesh> {
    let mut mesh = RenderMesh {
        vertices: Vec::new(),
        indices: Vec::new(),
        color,
    };
    append_shape(shape, &Pose::IDENTITY, &mut mesh)?;
    (!mesh.indices.is_empty()).then_some(mesh)
}

/// How a generated mesh must be wound before it is appended.
enum Winding {
    /// A convex solid: orient every triangle away from the centroid.
    Convex,
    /// Winding unknown or open surface: emit both sides.
    DoubleSided,
}

fn append_shape(shape: &dyn Shape, pose: &Pose, out: &mut RenderMesh) -> Option<()> {
    use Winding::*;
    let (vertices, indices, winding): (Vec<Vector>, Vec<[u32; 3]>, Winding) =
        match shape.as_typed_shape() {
            TypedShape::Cuboid(s) => tuple(s.to_trimesh(), Convex),
            TypedShape::Ball(s) => tuple(s.to_trimesh(BALL_THETA, BALL_PHI), Convex),
            TypedShape::Capsule(s) => tuple(s.to_trimesh(BALL_THETA, BALL_PHI), Convex),
            TypedShape::Cylinder(s) => tuple(s.to_trimesh(ROUND_SUBDIV), Convex),
            TypedShape::Cone(s) => tuple(s.to_trimesh(ROUND_SUBDIV), Convex),
            TypedShape::ConvexPolyhedron(s) => tuple(s.to_trimesh(), Convex),
            TypedShape::Triangle(t) => (vec![t.a, t.b, t.c], vec![[0, 1, 2]], DoubleSided),
            TypedShape::TriMesh(m) => (m.vertices().to_vec(), m.indices().to_vec(), DoubleSided),
            TypedShape::HeightField(h) => tuple(h.to_trimesh(), DoubleSided),
            TypedShape::Voxels(v) => tuple(v.to_trimesh(), DoubleSided),
            TypedShape::RoundCuboid(s) => rounded_min(&s.inner_shape, s.border_radius, 1),
            TypedShape::RoundConvexPolyhedron(s) => rounded_min(&s.inner_shape, s.border_radius, 1),
            TypedShape::RoundTriangle(s) => rounded_min(&s.inner_shape, s.border_radius, 1),
            // The side of a rounded cylinder or cone is curved: 4·12 = 48 segments around.
            TypedShape::RoundCylinder(s) => rounded_min(&s.inner_shape, s.border_radius, 12),
            TypedShape::RoundCone(s) => rounded_min(&s.inner_shape, s.border_radius, 12),
            TypedShape::Compound(c) => {
                for (sub_pose, sub_shape) in c.shapes() {
                    append_shape(sub_shape.as_ref(), &(*pose * *sub_pose), out)?;
                }
                return Some(());
            }
            TypedShape::Segment(_)
            | TypedShape::Polyline(_)
            | TypedShape::HalfSpace(_)
            | TypedShape::Custom(_) => return None,
        };
    let base = out.vertices.len() as u32;
    let n = vertices.len() as u32;
    if indices.iter().flatten().any(|&i| i >= n) {
        return None;
    }
    let centroid = vertices.iter().fold(Vector::ZERO, |a, &v| a + v) / (n.max(1) as f32);
    for tri in &indices {
        let [a, b, c] = tri.map(|i| vertices[i as usize]);
        match winding {
            Convex => {
                let outward = (b - a).cross(c - a).dot(a - centroid) >= 0.0;
                let t = if outward {
                    *tri
                } else {
                    [tri[0], tri[2], tri[1]]
                };
                out.indices.push(t.map(|i| i + base));
            }
            DoubleSided => {
                out.indices.push(tri.map(|i| i + base));
                out.indices.push([tri[0], tri[2], tri[1]].map(|i| i + base));
            }
        }
    }
    out.vertices
        .extend(vertices.iter().map(|&v| pose.transform_point(v).to_array()));
    Some(())
}

fn tuple<V>((v, i): (Vec<V>, Vec<[u32; 3]>), w: Winding) -> (Vec<V>, Vec<[u32; 3]>, Winding) {
    (v, i, w)
}

/// Grid cells per cube face edge for sampling directions of a rounded shape.
fn round_directions(border_radius: f32, min: i32) -> i32 {
    // 4 per face is ≤ 0.03 mm off the true surface for a 2 mm border; scale up for big borders.
    let by_radius = (border_radius / 0.002).ceil() as i32 * 4;
    by_radius.clamp(4, 16).max(min)
}

/// [`rounded`] with at least `min` cells per face edge (more for big borders).
fn rounded_min(
    inner: &dyn SupportMap,
    radius: f32,
    min: i32,
) -> (Vec<Vector>, Vec<[u32; 3]>, Winding) {
    rounded(inner, radius, round_directions(radius, min))
}

/// Mesh of the Minkowski sum of a convex shape and a ball: each vertex is the inner shape's
/// support point plus `radius` along a direction of a cube-sphere grid (`n` cells per face edge).
fn rounded(inner: &dyn SupportMap, radius: f32, n: i32) -> (Vec<Vector>, Vec<[u32; 3]>, Winding) {
    use std::collections::HashMap;
    let mut ids: HashMap<[i32; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let mut vertex = |c: [i32; 3]| -> u32 {
        *ids.entry(c).or_insert_with(|| {
            let dir = Vector::new(c[0] as f32, c[1] as f32, c[2] as f32).normalize();
            vertices.push(inner.local_support_point(dir) + dir * radius);
            (vertices.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        for sign in [-1, 1] {
            let point = |i: i32, j: i32| {
                let mut c = [0; 3];
                c[axis] = sign * n;
                c[(axis + 1) % 3] = -n + 2 * i;
                c[(axis + 2) % 3] = -n + 2 * j;
                c
            };
            for i in 0..n {
                for j in 0..n {
                    let q = [
                        vertex(point(i, j)),
                        vertex(point(i + 1, j)),
                        vertex(point(i + 1, j + 1)),
                        vertex(point(i, j + 1)),
                    ];
                    indices.push([q[0], q[1], q[2]]);
                    indices.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    (vertices, indices, Winding::Convex)
}

/// Sub-pixel bits of the fixed-point rasteriser.
const SUBPIXEL_BITS: u32 = 8;
const SUBPIXEL: i64 = 1 << SUBPIXEL_BITS;
/// Clip planes lie this many pixels outside the image, so clipped edges never show.
const GUARD_PX: f64 = 16.0;
const NUM_PLANES: usize = 6;
/// Most vertices a triangle can have after clipping by six planes.
const MAX_POLY: usize = 3 + NUM_PLANES;
/// Direction towards the light in the world frame (from above, slightly to one side), and
/// the ambient share of the intensity.
const LIGHT_WORLD: [f64; 3] = [-0.3, 0.2, 1.0];
const AMBIENT: f64 = 0.35;
/// Seed of the noise generator until [`Renderer::set_noise_seed`] is called.
pub const DEFAULT_NOISE_SEED: u64 = 0x5eed_ca3e;
/// Noise samples come from a table of 2^12 standard-normal draws, made once from the seed
/// (16 KiB, so it stays in L1), each picked by 12 random bits: four samples per RNG call instead
/// of one Ziggurat draw keeps a noisy frame near the cost of a clean one. Tails end near ±3.5σ.
const NOISE_TABLE_BITS: u32 = 12;

/// A pinhole RGB-D camera with reusable frame buffers.
pub struct Renderer {
    width: usize,
    height: usize,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    near: f64,
    far: f64,
    camera_to_world: [f64; 16],
    /// Clip planes `(a, b, c, d)·(x, y, z, 1) ≥ 0` in the camera frame.
    planes: [[f64; 4]; NUM_PLANES],
    /// Unit direction towards the light, camera frame.
    light: [f64; 3],
    depth_noise_std: f32,
    color_noise_std: f32,
    rng: SmallRng,
    /// Standard-normal draws, indexed at random per pixel (see [`NOISE_TABLE_BITS`]).
    gauss: Vec<f32>,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    /// 1/z per pixel; 0 = nothing drawn (every visible surface has 1/z ≥ 1/far > 0).
    inv_z: Vec<f32>,
    /// Scratch: the current instance's vertices in the camera frame, and their outcodes.
    cam: Vec<[f64; 3]>,
    outcodes: Vec<u8>,
}

impl Renderer {
    /// A renderer for `camera`. Degenerate values are repaired rather than rejected: size at
    /// least 1×1, near at least 1 mm, far beyond near.
    pub fn new(camera: &CameraConfig) -> Renderer {
        let width = camera.width.max(1) as usize;
        let height = camera.height.max(1) as usize;
        let near = if camera.near_m.is_finite() {
            camera.near_m.max(1e-3)
        } else {
            0.05
        };
        let far = if camera.far_m.is_finite() && camera.far_m > near {
            camera.far_m
        } else {
            near * 1e3
        };
        let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
        let camera_to_world = ipc_types::look_at(camera.position_m, camera.look_at_m, camera.up);
        let (umin, umax) = (-GUARD_PX, width as f64 + GUARD_PX);
        let (vmin, vmax) = (-GUARD_PX, height as f64 + GUARD_PX);
        let planes = [
            [0.0, 0.0, 1.0, -near],
            [0.0, 0.0, -1.0, far],
            [fx, 0.0, cx - umin, 0.0],
            [-fx, 0.0, umax - cx, 0.0],
            [0.0, fy, cy - vmin, 0.0],
            [0.0, -fy, vmax - cy, 0.0],
        ];
        let m = &camera_to_world;
        let l = normalize(LIGHT_WORLD);
        // Camera axes are the columns of the rotation: light_cam = Rᵀ · light_world.
        let light = [
            m[0] * l[0] + m[4] * l[1] + m[8] * l[2],
            m[1] * l[0] + m[5] * l[1] + m[9] * l[2],
            m[2] * l[0] + m[6] * l[1] + m[10] * l[2],
        ];
        let noise = |s: f64| {
            if s.is_finite() && s > 0.0 {
                s as f32
            } else {
                0.0
            }
        };
        Renderer {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            near,
            far,
            camera_to_world,
            planes,
            light,
            depth_noise_std: noise(camera.depth_noise_std_m),
            color_noise_std: noise(camera.color_noise_std),
            rng: SmallRng::seed_from_u64(DEFAULT_NOISE_SEED),
            gauss: gaussian_table(DEFAULT_NOISE_SEED),
            rgb: vec![0; width * height * 3],
            depth: vec![0.0; width * height],
            inv_z: vec![0.0; width * height],
            cam: Vec::new(),
            outcodes: Vec::new(),
        }
    }

    /// Camera-to-world pose, 4 × 4 row-major (what goes into `FrameHeader::camera_to_world`).
    pub fn camera_to_world(&self) -> [f64; 16] {
        self.camera_to_world
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Restarts the noise generator, so a run is reproducible from its seed.
    pub fn set_noise_seed(&mut self, seed: u64) {
        self.rng = SmallRng::seed_from_u64(seed);
        self.gauss = gaussian_table(seed);
    }

    /// Renders the instances; returns RGB8 (`w·h·3`, row-major) and depth (`w·h` f32 metres
    /// along the optical axis, 0.0 = no hit). The buffers are reused from frame to frame.
    pub fn render(&mut self, instances: &[RenderInstance]) -> (&[u8], &[f32]) {
        let (mut rgb, mut depth) = (
            std::mem::take(&mut self.rgb),
            std::mem::take(&mut self.depth),
        );
        self.render_into(instances, &mut rgb, &mut depth);
        (self.rgb, self.depth) = (rgb, depth);
        (&self.rgb, &self.depth)
    }

    /// Renders straight into caller buffers (a loaned shared-memory frame): `rgb` of `w·h·3`
    /// bytes and `depth` of `w·h` values, every element written.
    ///
    /// # Panics
    /// If a buffer has another length (a programming error: the frame layout fixes both).
    pub fn render_into(&mut self, instances: &[RenderInstance], rgb: &mut [u8], depth: &mut [f32]) {
        let pixels = self.width * self.height;
        assert!(
            rgb.len() == 3 * pixels && depth.len() == pixels,
            "frame buffers of another size"
        );
        rgb.fill(0);
        self.inv_z.fill(0.0);
        for inst in instances {
            self.draw_instance(inst, rgb);
        }
        self.resolve(rgb, depth);
    }

    fn draw_instance(&mut self, inst: &RenderInstance, rgb: &mut [u8]) {
        let mesh = inst.mesh;
        // world_to_camera · pose as a 3 × 4 matrix in f64.
        let m = &self.camera_to_world;
        let r_col = |i: usize| {
            let c = inst.pose.transform_vector(Vector::from_array({
                let mut e = [0.0; 3];
                e[i] = 1.0;
                e
            }));
            [c.x as f64, c.y as f64, c.z as f64]
        };
        let pr = [r_col(0), r_col(1), r_col(2)];
        let t = inst.pose.translation;
        let dt = [t.x as f64 - m[3], t.y as f64 - m[7], t.z as f64 - m[11]];
        // Row k of Rcamᵀ is camera axis k = column k of the camera rotation.
        let axis = |k: usize| [m[k], m[4 + k], m[8 + k]];
        let mut xf = [[0.0f64; 4]; 3];
        for (k, row) in xf.iter_mut().enumerate() {
            let a = axis(k);
            for (j, col) in pr.iter().enumerate() {
                row[j] = dot(a, *col);
            }
            row[3] = dot(a, dt);
        }
        self.cam.clear();
        self.outcodes.clear();
        let planes = self.planes;
        for v in &mesh.vertices {
            let p = [v[0] as f64, v[1] as f64, v[2] as f64];
            let c = [
                xf[0][0] * p[0] + xf[0][1] * p[1] + xf[0][2] * p[2] + xf[0][3],
                xf[1][0] * p[0] + xf[1][1] * p[1] + xf[1][2] * p[2] + xf[1][3],
                xf[2][0] * p[0] + xf[2][1] * p[1] + xf[2][2] * p[2] + xf[2][3],
            ];
            let mut code = 0u8;
            for (i, pl) in planes.iter().enumerate() {
                if plane_dist(pl, c) < 0.0 {
                    code |= 1 << i;
                }
            }
            self.cam.push(c);
            self.outcodes.push(code);
        }
        let nv = self.cam.len();
        for tri in &mesh.indices {
            let [i0, i1, i2] = tri.map(|i| i as usize);
            if i0 >= nv || i1 >= nv || i2 >= nv {
                continue;
            }
            let (o0, o1, o2) = (self.outcodes[i0], self.outcodes[i1], self.outcodes[i2]);
            if o0 & o1 & o2 != 0 {
                continue;
            }
            let (p0, p1, p2) = (self.cam[i0], self.cam[i1], self.cam[i2]);
            let n = cross(sub(p1, p0), sub(p2, p0));
            let d = dot(n, p0);
            // Front-facing iff the camera (origin) is on the outer side of the plane.
            if d >= 0.0 || !d.is_finite() {
                continue;
            }
            let plane = self.inv_z_plane(n, d);
            let color = self.shade(mesh.color, n);
            let mut poly = [[0.0; 3]; MAX_POLY];
            poly[..3].copy_from_slice(&[p0, p1, p2]);
            let mut len = 3;
            let mask = o0 | o1 | o2;
            if mask != 0 {
                len = clip_polygon(&mut poly, len, &self.planes, mask);
                if len < 3 {
                    continue;
                }
            }
            let mut screen = [[0i64; 2]; MAX_POLY];
            for (s, p) in screen.iter_mut().zip(&poly[..len]) {
                let u = self.fx * p[0] / p[2] + self.cx;
                let v = self.fy * p[1] / p[2] + self.cy;
                *s = [
                    (u * SUBPIXEL as f64).round() as i64,
                    (v * SUBPIXEL as f64).round() as i64,
                ];
            }
            for k in 1..len - 1 {
                self.fill_triangle(rgb, [screen[0], screen[k], screen[k + 1]], plane, color);
            }
        }
    }

    /// 1/z as an affine function `a·u + b·v + c` of the image point, from the camera-frame
    /// plane `n·p = d`: a ray `z·((u−cx)/fx, (v−cy)/fy, 1)` meets it at `1/z = n·ray/d`.
    fn inv_z_plane(&self, n: [f64; 3], d: f64) -> [f32; 3] {
        let a = n[0] / (self.fx * d);
        let b = n[1] / (self.fy * d);
        let c = (n[2] - n[0] * self.cx / self.fx - n[1] * self.cy / self.fy) / d;
        [a as f32, b as f32, c as f32]
    }

    /// Lambert + ambient for a camera-frame (unnormalised) normal.
    fn shade(&self, color: [u8; 3], n: [f64; 3]) -> [u8; 3] {
        let n = normalize(n);
        let i = AMBIENT + (1.0 - AMBIENT) * dot(n, self.light).max(0.0);
        color.map(|c| (c as f64 * i).round().clamp(0.0, 255.0) as u8)
    }

    /// Fills the pixels whose centres lie inside a screen triangle (fixed point), row by row.
    fn fill_triangle(
        &mut self,
        rgb: &mut [u8],
        mut v: [[i64; 2]; 3],
        plane: [f32; 3],
        color: [u8; 3],
    ) {
        let area =
            (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0]);
        if area == 0 {
            return;
        }
        if area < 0 {
            v.swap(1, 2);
        }
        // Edge k runs v[k] → v[k+1]; inside is E = A·x + B·y + C ≥ threshold.
        let mut edges = [[0i64; 4]; 3];
        for (k, e) in edges.iter_mut().enumerate() {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let ea = -(b[1] - a[1]);
            let eb = b[0] - a[0];
            let ec = -(ea * a[0] + eb * a[1]);
            // Ties (a centre exactly on the edge) go to one of the two triangles sharing it.
            let owns_ties = ea > 0 || (ea == 0 && eb > 0);
            *e = [ea, eb, ec, if owns_ties { 0 } else { 1 }];
        }
        let ymin = v.iter().map(|p| p[1]).min().unwrap_or(0);
        let ymax = v.iter().map(|p| p[1]).max().unwrap_or(0);
        let row_lo = ceil_div(ymin, SUBPIXEL).max(0);
        let row_hi = ymax.div_euclid(SUBPIXEL).min(self.height as i64 - 1);
        let w_last = self.width as i64 - 1;
        let [pa, pb, pc] = plane;
        for py in row_lo..=row_hi {
            let y = py * SUBPIXEL;
            let (mut lo, mut hi) = (0i64, w_last);
            for &[ea, eb, ec, thr] in &edges {
                // E(px) = k·px + e0 with the sample at x = px·SUBPIXEL.
                let k = ea * SUBPIXEL;
                let e0 = eb * y + ec;
                if k > 0 {
                    lo = lo.max(ceil_div(thr - e0, k));
                } else if k < 0 {
                    hi = hi.min((e0 - thr).div_euclid(-k));
                } else if e0 < thr {
                    hi = -1;
                }
            }
            if lo > hi {
                continue;
            }
            let row = py as usize * self.width;
            let w_row = pb * py as f32 + pc;
            for px in lo as usize..=hi as usize {
                let w = pa * px as f32 + w_row;
                let i = row + px;
                if w > self.inv_z[i] {
                    self.inv_z[i] = w;
                    rgb[3 * i..3 * i + 3].copy_from_slice(&color);
                }
            }
        }
    }

    /// 1/z → depth, then noise on hit pixels.
    fn resolve(&mut self, rgb: &mut [u8], depth: &mut [f32]) {
        let (near, far) = (self.near as f32, self.far as f32);
        for (d, &w) in depth.iter_mut().zip(&self.inv_z) {
            // Clipping keeps 1/z inside [1/far, 1/near] up to rounding; clamp that away.
            *d = if w > 0.0 {
                (1.0 / w).clamp(near, far)
            } else {
                0.0
            };
        }
        let mask = (1u64 << NOISE_TABLE_BITS) - 1;
        if self.color_noise_std > 0.0 {
            // Before depth noise, so "hit" is judged on the clean depth.
            let s = self.color_noise_std;
            for (px, &d) in rgb.chunks_exact_mut(3).zip(depth.iter()) {
                if d > 0.0 {
                    let bits = self.rng.next_u64();
                    for (k, c) in px.iter_mut().enumerate() {
                        let n = self.gauss[((bits >> (16 * k)) & mask) as usize];
                        // +0.5 then truncation rounds (values are clamped to ≥ 0 first).
                        *c = (*c as f32 + s * n + 0.5).clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
        if self.depth_noise_std > 0.0 {
            let s = self.depth_noise_std;
            for quad in depth.chunks_mut(4) {
                let bits = self.rng.next_u64();
                for (k, d) in quad.iter_mut().enumerate() {
                    if *d > 0.0 {
                        let n = self.gauss[((bits >> (16 * k)) & mask) as usize];
                        *d = (*d + s * n).max(near);
                    }
                }
            }
        }
    }
}

/// `2^NOISE_TABLE_BITS` standard-normal draws from `seed`, centred and scaled to unit variance.
fn gaussian_table(seed: u64) -> Vec<f32> {
    let mut rng = SmallRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let n = 1usize << NOISE_TABLE_BITS;
    let mut t: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
    let mean = t.iter().sum::<f64>() / n as f64;
    let std = (t.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    t.iter_mut().for_each(|x| *x = (*x - mean) / std);
    t.into_iter().map(|x| x as f32).collect()
}

/// Sutherland–Hodgman against the planes in `mask`; returns the new vertex count. An edge's
/// intersection is computed from its endpoints in a canonical order, so two triangles sharing
/// the edge get bit-identical points.
fn clip_polygon(
    poly: &mut [[f64; 3]; MAX_POLY],
    mut len: usize,
    planes: &[[f64; 4]; NUM_PLANES],
    mask: u8,
) -> usize {
    let mut out = [[0.0; 3]; MAX_POLY];
    for (i, pl) in planes.iter().enumerate() {
        if mask & (1 << i) == 0 {
            continue;
        }
        let mut n = 0;
        for k in 0..len {
            let a = poly[k];
            let b = poly[(k + 1) % len];
            let (da, db) = (plane_dist(pl, a), plane_dist(pl, b));
            if da >= 0.0 && n < MAX_POLY {
                out[n] = a;
                n += 1;
            }
            if (da >= 0.0) != (db >= 0.0) && n < MAX_POLY {
                let (p, q, dp, dq) = if lex_less(a, b) {
                    (a, b, da, db)
                } else {
                    (b, a, db, da)
                };
                let t = dp / (dp - dq);
                out[n] = [
                    p[0] + t * (q[0] - p[0]),
                    p[1] + t * (q[1] - p[1]),
                    p[2] + t * (q[2] - p[2]),
                ];
                n += 1;
            }
        }
        poly[..n].copy_from_slice(&out[..n]);
        len = n;
        if len < 3 {
            return len;
        }
    }
    len
}

fn lex_less(a: [f64; 3], b: [f64; 3]) -> bool {
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Less)
}

fn plane_dist(pl: &[f64; 4], p: [f64; 3]) -> f64 {
    pl[0] * p[0] + pl[1] * p[1] + pl[2] * p[2] + pl[3]
}

fn ceil_div(n: i64, d: i64) -> i64 {
    -(-n).div_euclid(d)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        [a[0] / n, a[1] / n, a[2] / n]
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::math::Rotation;
    use rapier3d::parry::shape::{
        Ball, Capsule, Compound, Cone, ConvexPolyhedron, Cuboid, Cylinder, HalfSpace,
        RoundConvexPolyhedron, RoundCuboid, RoundCylinder, SharedShape, TriMesh,
    };
    use rapier3d::prelude::{ColliderBuilder, PhysicsWorld, Ray, RigidBodyBuilder};

    const TABLE_COLOR: [u8; 3] = [120, 110, 100];

    fn camera() -> CameraConfig {
        CameraConfig::default()
    }

    fn tilted_camera() -> CameraConfig {
        CameraConfig {
            position_m: [0.1, -0.35, 0.55],
            look_at_m: [0.5, 0.05, 0.0],
            up: [0.0, 0.0, 1.0],
            ..CameraConfig::default()
        }
    }

    /// A 4 m × 4 m table whose top is the plane z = 0.
    fn table() -> (RenderMesh, Pose) {
        let mesh = mesh_from_shape(&Cuboid::new(Vector::new(2.0, 2.0, 0.05)), TABLE_COLOR);
        (
            mesh.expect("table mesh"),
            Pose::from_translation(Vector::new(0.5, 0.0, -0.05)),
        )
    }

    fn prism_points() -> Vec<Vector> {
        let (hx, hy, hz) = (0.0465, 0.025, 0.0245);
        [-hy, hy]
            .iter()
            .flat_map(|&y| {
                [
                    Vector::new(-hx, y, -hz),
                    Vector::new(hx, y, -hz),
                    Vector::new(0.0, y, hz),
                ]
            })
            .collect()
    }

    /// Camera-frame ray (z = 1) of pixel (u, v), in the world frame.
    fn pixel_ray(r: &Renderer, u: usize, v: usize) -> ([f64; 3], [f64; 3]) {
        let m = r.camera_to_world();
        let c = [(u as f64 - r.cx) / r.fx, (v as f64 - r.cy) / r.fy, 1.0];
        let d = [
            m[0] * c[0] + m[1] * c[1] + m[2] * c[2],
            m[4] * c[0] + m[5] * c[1] + m[6] * c[2],
            m[8] * c[0] + m[9] * c[1] + m[10] * c[2],
        ];
        ([m[3], m[7], m[11]], d)
    }

    /// Image point and depth of a world point.
    fn project(r: &Renderer, p: [f64; 3]) -> (f64, f64, f64) {
        let m = r.camera_to_world();
        let d = [p[0] - m[3], p[1] - m[7], p[2] - m[11]];
        let c = [
            m[0] * d[0] + m[4] * d[1] + m[8] * d[2],
            m[1] * d[0] + m[5] * d[1] + m[9] * d[2],
            m[2] * d[0] + m[6] * d[1] + m[10] * d[2],
        ];
        (r.fx * c[0] / c[2] + r.cx, r.fy * c[1] / c[2] + r.cy, c[2])
    }

    /// Analytic depth of the plane z = 0 at pixel (u, v), if it lies in front of the camera.
    fn table_depth(r: &Renderer, u: usize, v: usize) -> Option<f64> {
        let (o, d) = pixel_ray(r, u, v);
        let t = -o[2] / d[2];
        (t > 0.0).then_some(t)
    }

    fn check_outward(mesh: &RenderMesh, name: &str) {
        let n = mesh.vertices.len() as f32;
        let c = mesh
            .vertices
            .iter()
            .fold(Vector::ZERO, |a, v| a + Vector::from_array(*v))
            / n;
        for tri in &mesh.indices {
            let [a, b, cc] = tri.map(|i| Vector::from_array(mesh.vertices[i as usize]));
            let nrm = (b - a).cross(cc - a);
            if nrm.length() < 1e-9 {
                continue;
            }
            assert!(nrm.dot(a - c) > 0.0, "{name}: inward triangle {tri:?}");
        }
    }

    fn bounds(mesh: &RenderMesh) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for v in &mesh.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    #[test]
    fn meshes_of_solid_shapes_are_outward_and_fit_their_shapes() {
        let prism = ConvexPolyhedron::from_convex_hull(&prism_points()).expect("hull");
        let shapes: Vec<(&str, Box<dyn Shape>)> = vec![
            (
                "cuboid",
                Box::new(Cuboid::new(Vector::new(0.05, 0.025, 0.0125))),
            ),
            (
                "round cuboid",
                Box::new(RoundCuboid {
                    inner_shape: Cuboid::new(Vector::new(0.024, 0.024, 0.024)),
                    border_radius: 0.001,
                }),
            ),
            ("cylinder", Box::new(Cylinder::new(0.025, 0.0225))),
            (
                "round cylinder",
                Box::new(RoundCylinder {
                    inner_shape: Cylinder::new(0.024, 0.0215),
                    border_radius: 0.001,
                }),
            ),
            ("cone", Box::new(Cone::new(0.03, 0.02))),
            ("ball", Box::new(Ball::new(0.03))),
            ("capsule", Box::new(Capsule::new_z(0.02, 0.01))),
            ("prism", Box::new(prism.clone())),
            (
                "round prism",
                Box::new(RoundConvexPolyhedron {
                    inner_shape: prism,
                    border_radius: 0.002,
                }),
            ),
        ];
        for (name, shape) in &shapes {
            let mesh = mesh_from_shape(shape.as_ref(), [1, 2, 3])
                .unwrap_or_else(|| panic!("{name}: no mesh"));
            assert_eq!(mesh.color, [1, 2, 3]);
            check_outward(&mesh, name);
            let aabb = shape.compute_local_aabb();
            let (lo, hi) = bounds(&mesh);
            for k in 0..3 {
                // Tessellation only cuts inside curved surfaces, by well under a millimetre.
                assert!(
                    lo[k] >= aabb.mins[k] - 1e-5 && lo[k] <= aabb.mins[k] + 5e-4,
                    "{name}"
                );
                assert!(
                    hi[k] <= aabb.maxs[k] + 1e-5 && hi[k] >= aabb.maxs[k] - 5e-4,
                    "{name}"
                );
            }
        }
    }

    #[test]
    fn compounds_trimeshes_and_infinite_shapes() {
        let cube = SharedShape::cuboid(0.01, 0.01, 0.01);
        let compound = Compound::new(vec![
            (
                Pose::from_translation(Vector::new(0.1, 0.0, 0.0)),
                cube.clone(),
            ),
            (Pose::from_translation(Vector::new(-0.1, 0.0, 0.0)), cube),
        ]);
        let mesh = mesh_from_shape(&compound, [9, 9, 9]).expect("compound");
        assert_eq!(mesh.indices.len(), 24);
        let (lo, hi) = bounds(&mesh);
        assert!((lo[0] + 0.11).abs() < 1e-6 && (hi[0] - 0.11).abs() < 1e-6);
        assert!((hi[1] - 0.01).abs() < 1e-6);

        let tri = TriMesh::new(
            vec![
                Vector::new(0.0, 0.0, 0.0),
                Vector::new(1.0, 0.0, 0.0),
                Vector::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2]],
        )
        .expect("trimesh");
        let mesh = mesh_from_shape(&tri, [9, 9, 9]).expect("trimesh mesh");
        assert_eq!(
            mesh.indices,
            vec![[0, 1, 2], [0, 2, 1]],
            "open surfaces get both sides"
        );
        assert!(mesh_from_shape(&HalfSpace::new(Vector::Z), [0, 0, 0]).is_none());
    }

    #[test]
    fn bare_table_depth_matches_analytic_depth() {
        let (mesh, pose) = table();
        for cam in [camera(), tilted_camera()] {
            let mut r = Renderer::new(&cam);
            let (w, h) = (r.width(), r.height());
            let expected: Vec<Option<f64>> =
                (0..w * h).map(|i| table_depth(&r, i % w, i / w)).collect();
            let (rgb, depth) = r.render(&[RenderInstance { mesh: &mesh, pose }]);
            let mut worst = 0.0f64;
            for (i, e) in expected.iter().enumerate() {
                let e = e.expect("every pixel sees the 4 m table");
                worst = worst.max((depth[i] as f64 - e).abs());
                assert!(rgb[3 * i] > 0, "pixel {i} is lit");
            }
            assert!(worst < 1e-3, "worst depth error {worst} m");
            assert!(
                worst < 1e-5,
                "planes are exact up to f32 rounding: {worst} m"
            );
        }
        // Looking straight down from 0.7 m: 0.7 everywhere.
        let mut r = Renderer::new(&camera());
        let (_, depth) = r.render(&[RenderInstance { mesh: &mesh, pose }]);
        assert!((depth[240 * 640 + 320] - 0.7).abs() < 1e-6);
    }

    /// Fraction of pixels where rasterised and ray-cast depth agree within 1 mm.
    fn ray_cast_agreement(cam: &CameraConfig) -> f64 {
        let mut world = PhysicsWorld::default();
        let fixed = |x: f32, y: f32, z: f32, yaw: f32, roll: f32| {
            RigidBodyBuilder::fixed()
                .pose(Pose::from_parts(
                    Vector::new(x, y, z),
                    Rotation::from_rotation_z(yaw) * Rotation::from_rotation_x(roll),
                ))
                .build()
        };
        let mut add = |body, collider, color: [u8; 3]| {
            let (_, c) = world.insert(body, collider);
            (c, color)
        };
        let mut colors = vec![add(
            fixed(0.5, 0.0, -0.05, 0.0, 0.0),
            ColliderBuilder::cuboid(2.0, 2.0, 0.05).build(),
            TABLE_COLOR,
        )];
        colors.push(add(
            fixed(0.45, -0.1, 0.025, 0.4, 0.0),
            ColliderBuilder::cuboid(0.025, 0.025, 0.025).build(),
            [78, 121, 167],
        ));
        colors.push(add(
            fixed(0.6, 0.1, 0.025, -0.7, 0.0),
            ColliderBuilder::cuboid(0.05, 0.025, 0.025).build(),
            [89, 161, 79],
        ));
        colors.push(add(
            fixed(0.52, 0.02, 0.06, 0.9, 0.5),
            ColliderBuilder::round_cuboid(0.049, 0.024, 0.0115, 0.001).build(),
            [242, 142, 43],
        ));
        // Cylinder standing (parry's axis is y: roll it up to z) and one lying.
        colors.push(add(
            fixed(0.35, 0.12, 0.025, 0.0, std::f32::consts::FRAC_PI_2),
            ColliderBuilder::cylinder(0.025, 0.0225).build(),
            [237, 201, 72],
        ));
        colors.push(add(
            fixed(0.65, -0.12, 0.0225, 0.3, 0.0),
            ColliderBuilder::cylinder(0.025, 0.0225).build(),
            [255, 87, 89],
        ));
        colors.push(add(
            fixed(0.4, 0.0, 0.0245, -0.2, 0.0),
            ColliderBuilder::convex_hull(&prism_points())
                .expect("prism")
                .build(),
            [176, 122, 161],
        ));
        colors.push(add(
            fixed(0.58, -0.02, 0.0245, 1.2, 0.0),
            ColliderBuilder::round_convex_hull(&prism_points(), 0.001)
                .expect("round prism")
                .build(),
            [118, 183, 178],
        ));
        world.step();

        let meshes: Vec<(RenderMesh, Pose)> = colors
            .iter()
            .map(|&(h, color)| {
                let co = &world.colliders[h];
                (
                    mesh_from_shape(co.shape(), color).expect("mesh"),
                    *co.position(),
                )
            })
            .collect();
        let instances: Vec<RenderInstance> = meshes
            .iter()
            .map(|(mesh, pose)| RenderInstance { mesh, pose: *pose })
            .collect();
        let mut r = Renderer::new(cam);
        let (w, h) = (r.width(), r.height());
        let rays: Vec<_> = (0..w * h).map(|i| pixel_ray(&r, i % w, i / w)).collect();
        let (_, depth) = r.render(&instances);
        let depth = depth.to_vec();
        let qp = world.query_pipeline();
        let mut agree = 0usize;
        let mut object_pixels = 0usize;
        for (i, (o, d)) in rays.iter().enumerate() {
            let ray = Ray::new(
                Vector::new(o[0] as f32, o[1] as f32, o[2] as f32),
                Vector::new(d[0] as f32, d[1] as f32, d[2] as f32),
            );
            // The ray's direction has z = 1 in the camera frame: toi is the optical depth.
            let cast = qp
                .cast_ray(&ray, cam.far_m as f32, true)
                .map(|(_, toi)| toi as f64)
                .filter(|&t| t >= cam.near_m);
            let raster = (depth[i] > 0.0).then_some(depth[i] as f64);
            let ok = match (cast, raster) {
                (Some(a), Some(b)) => (a - b).abs() <= 1e-3,
                (None, None) => true,
                _ => false,
            };
            agree += ok as usize;
            object_pixels +=
                cast.is_some_and(|t| table_depth(&r, i % w, i / w).unwrap() - t > 0.01) as usize;
        }
        assert!(
            object_pixels > 5000,
            "the objects are in view: {object_pixels} px"
        );
        agree as f64 / (w * h) as f64
    }

    #[test]
    fn rasterised_depth_agrees_with_ray_casting() {
        for (name, cam) in [("down", camera()), ("tilted", tilted_camera())] {
            let a = ray_cast_agreement(&cam);
            eprintln!(
                "ray-cast agreement within 1 mm ({name} camera): {:.3} %",
                100.0 * a
            );
            assert!(a >= 0.98, "{name}: only {:.3} % agree", 100.0 * a);
        }
    }

    #[test]
    fn box_colour_and_depth_appear_at_its_projected_pixel() {
        let (table, table_pose) = table();
        let color = [255, 87, 89];
        let cube =
            mesh_from_shape(&Cuboid::new(Vector::new(0.025, 0.025, 0.025)), color).expect("cube");
        let pose = Pose::from_translation(Vector::new(0.56, 0.08, 0.025));
        let mut r = Renderer::new(&camera());
        let (u, v, z) = project(&r, [0.56, 0.08, 0.05]);
        let top = r.shade(color, [0.0, 0.0, -1.0]);
        let bare = r.shade(TABLE_COLOR, [0.0, 0.0, -1.0]);
        let (tu, tv, _) = project(&r, [0.40, -0.10, 0.0]);
        let (rgb, depth) = r.render(&[
            RenderInstance {
                mesh: &table,
                pose: table_pose,
            },
            RenderInstance { mesh: &cube, pose },
        ]);
        let i = v.round() as usize * 640 + u.round() as usize;
        assert_eq!(&rgb[3 * i..3 * i + 3], &top);
        assert!((depth[i] as f64 - z).abs() < 1e-5 && (z - 0.65).abs() < 1e-9);
        assert!(top[0] > top[1] && top[0] > top[2], "red stays red: {top:?}");
        let j = tv.round() as usize * 640 + tu.round() as usize;
        assert_eq!(&rgb[3 * j..3 * j + 3], &bare);
        assert!((depth[j] - 0.7).abs() < 1e-6);
        // Lambert: a wall facing away from the light is darker than the top.
        let side = r.shade(color, [0.3, 0.0, 0.0]);
        assert!(side[0] < top[0]);
    }

    #[test]
    fn triangles_crossing_the_near_and_far_planes_are_clipped_not_dropped() {
        let (mesh, pose) = table();
        // Low and looking ahead: the table under the camera is nearer than `near`, parts far
        // away are beyond `far`, and half of it lies behind the camera.
        let cam = CameraConfig {
            position_m: [0.0, 0.0, 0.06],
            look_at_m: [0.3, 0.0, 0.0],
            up: [0.0, 0.0, 1.0],
            near_m: 0.12,
            far_m: 1.0,
            ..CameraConfig::default()
        };
        let mut r = Renderer::new(&cam);
        let (w, h) = (r.width(), r.height());
        let expected: Vec<Option<f64>> =
            (0..w * h).map(|i| table_depth(&r, i % w, i / w)).collect();
        let (_, depth) = r.render(&[RenderInstance { mesh: &mesh, pose }]);
        let (mut seen, mut clipped_near, mut clipped_far) = (0, 0, 0);
        for (i, e) in expected.iter().enumerate() {
            let d = depth[i] as f64;
            match *e {
                // Pixels within 0.1 mm of a clip plane may go either way.
                Some(e) if (e - cam.near_m).abs() < 1e-4 || (e - cam.far_m).abs() < 1e-4 => {}
                Some(e) if e > cam.near_m && e < cam.far_m => {
                    assert!((d - e).abs() < 1e-3, "pixel {i}: {d} vs {e}");
                    seen += 1;
                }
                Some(e) => {
                    assert_eq!(d, 0.0, "pixel {i} at {e} m is outside [near, far]");
                    if e < cam.near_m {
                        clipped_near += 1;
                    } else {
                        clipped_far += 1;
                    }
                }
                None => assert_eq!(d, 0.0, "pixel {i} looks above the horizon"),
            }
        }
        assert!(
            seen > 50_000 && clipped_near > 1_000 && clipped_far > 1_000,
            "{seen} {clipped_near} {clipped_far}"
        );
        assert!(
            seen + clipped_near + clipped_far > w * h / 2,
            "{seen} {clipped_near} {clipped_far}"
        );
    }

    #[test]
    fn shared_edges_leave_no_cracks() {
        // A plane at z = 0 cut into many irregular triangles: every pixel must be covered.
        let n = 23;
        let mut vertices = Vec::new();
        let mut state = 12345u32;
        let mut jitter = || {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            ((state >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 0.6
        };
        for i in 0..=n {
            for j in 0..=n {
                let inner = i > 0 && i < n && j > 0 && j < n;
                let (di, dj) = if inner {
                    (jitter(), jitter())
                } else {
                    (0.0, 0.0)
                };
                let x = 0.1 + 0.8 * (i as f32 + di) / n as f32;
                let y = -0.4 + 0.8 * (j as f32 + dj) / n as f32;
                vertices.push([x, y, 0.0]);
            }
        }
        let mut indices = Vec::new();
        for i in 0..n as u32 {
            for j in 0..n as u32 {
                let k = |a: u32, b: u32| a * (n as u32 + 1) + b;
                indices.push([k(i, j), k(i + 1, j), k(i + 1, j + 1)]);
                indices.push([k(i, j), k(i + 1, j + 1), k(i, j + 1)]);
            }
        }
        let mesh = RenderMesh {
            vertices,
            indices,
            color: [200, 200, 200],
        };
        for cam in [camera(), tilted_camera()] {
            let mut r = Renderer::new(&cam);
            let (_, depth) = r.render(&[RenderInstance {
                mesh: &mesh,
                pose: Pose::IDENTITY,
            }]);
            let depth = depth.to_vec();
            // Only look at pixels well inside the plane's image.
            let (w, h) = (r.width(), r.height());
            let mut holes = 0;
            for v in 0..h {
                for u in 0..w {
                    let (o, d) = pixel_ray(&r, u, v);
                    let t = -o[2] / d[2];
                    let (x, y) = (o[0] + t * d[0], o[1] + t * d[1]);
                    if (0.12..0.88).contains(&x) && (-0.38..0.38).contains(&y) {
                        holes += (depth[v * w + u] == 0.0) as usize;
                    }
                }
            }
            assert_eq!(holes, 0);
        }
    }

    #[test]
    fn noise_is_seeded_and_has_the_configured_spread() {
        let (mesh, pose) = table();
        let cam = CameraConfig {
            depth_noise_std_m: 0.003,
            color_noise_std: 4.0,
            ..CameraConfig::default()
        };
        let inst = [RenderInstance { mesh: &mesh, pose }];
        let mut clean = Renderer::new(&camera());
        let (clean_rgb, _) = clean.render(&inst);
        let clean_rgb = clean_rgb.to_vec();
        let mut r = Renderer::new(&cam);
        let (rgb, depth) = r.render(&inst);
        let (rgb, depth) = (rgb.to_vec(), depth.to_vec());
        let stats = |e: &mut dyn Iterator<Item = f64>| {
            let (mut n, mut s, mut s2) = (0.0, 0.0, 0.0);
            for x in e {
                n += 1.0;
                s += x;
                s2 += x * x;
            }
            (s / n, (s2 / n - (s / n).powi(2)).sqrt())
        };
        let (mean, std) = stats(&mut depth.iter().map(|&d| d as f64 - 0.7));
        assert!(
            mean.abs() < 1e-4 && (std - 0.003).abs() < 3e-4,
            "{mean} {std}"
        );
        let (mean, std) = stats(
            &mut rgb
                .iter()
                .zip(&clean_rgb)
                .map(|(&a, &b)| a as f64 - b as f64),
        );
        assert!(mean.abs() < 0.1 && (std - 4.0).abs() < 0.4, "{mean} {std}");
        // Reproducible from the seed; a new frame draws new noise.
        r.set_noise_seed(DEFAULT_NOISE_SEED);
        let (_, again) = r.render(&inst);
        assert_eq!(again, &depth[..]);
        let (_, next) = r.render(&inst);
        assert_ne!(next, &depth[..]);
    }

    #[test]
    fn frames_reuse_buffers_and_clear_between_renders() {
        let (mesh, pose) = table();
        let mut r = Renderer::new(&camera());
        let (rgb, depth) = r.render(&[RenderInstance { mesh: &mesh, pose }]);
        assert_eq!((rgb.len(), depth.len()), (640 * 480 * 3, 640 * 480));
        let (p_rgb, p_depth) = (rgb.as_ptr(), depth.as_ptr());
        let (rgb, depth) = r.render(&[]);
        assert_eq!((rgb.as_ptr(), depth.as_ptr()), (p_rgb, p_depth));
        assert!(rgb.iter().all(|&c| c == 0) && depth.iter().all(|&d| d == 0.0));
    }
}
