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
use rand::SeedableRng;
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
            TypedShape::RoundCuboid(s) => {
                rounded(&s.inner_shape, s.border_radius, round_directions(s.border_radius, 1))
            }
            TypedShape::RoundConvexPolyhedron(s) => {
                rounded(&s.inner_shape, s.border_radius, round_directions(s.border_radius, 1))
            }
            TypedShape::RoundTriangle(s) => {
                rounded(&s.inner_shape, s.border_radius, round_directions(s.border_radius, 1))
            }
            // The side of a rounded cylinder or cone is curved: 4·12 = 48 segments around.
            TypedShape::RoundCylinder(s) => {
                rounded(&s.inner_shape, s.border_radius, round_directions(s.border_radius, 12))
            }
            TypedShape::RoundCone(s) => {
                rounded(&s.inner_shape, s.border_radius, round_directions(s.border_radius, 12))
            }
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
                let t = if outward { *tri } else { [tri[0], tri[2], tri[1]] };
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

/// Mesh of the Minkowski sum of a convex shape and a ball: each vertex is the inner shape's
/// support point plus `radius` along a direction of a cube-sphere grid (`n` cells per face edge).
fn rounded(
    inner: &dyn SupportMap,
    radius: f32,
    n: i32,
) -> (Vec<Vector>, Vec<[u32; 3]>, Winding) {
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
        let noise = |s: f64| if s.is_finite() && s > 0.0 { s as f32 } else { 0.0 };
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
    }

    /// Renders the instances; returns RGB8 (`w·h·3`, row-major) and depth (`w·h` f32 metres
    /// along the optical axis, 0.0 = no hit). The buffers are reused from frame to frame.
    pub fn render(&mut self, instances: &[RenderInstance]) -> (&[u8], &[f32]) {
        self.rgb.fill(0);
        self.inv_z.fill(0.0);
        for inst in instances {
            self.draw_instance(inst);
        }
        self.resolve();
        (&self.rgb, &self.depth)
    }

    fn draw_instance(&mut self, inst: &RenderInstance) {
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
        let dt = [
            t.x as f64 - m[3],
            t.y as f64 - m[7],
            t.z as f64 - m[11],
        ];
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
                self.fill_triangle([screen[0], screen[k], screen[k + 1]], plane, color);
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
    fn fill_triangle(&mut self, mut v: [[i64; 2]; 3], plane: [f32; 3], color: [u8; 3]) {
        let area = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1])
            - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0]);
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
                    self.rgb[3 * i..3 * i + 3].copy_from_slice(&color);
                }
            }
        }
    }

    /// 1/z → depth, then noise on hit pixels.
    fn resolve(&mut self) {
        let (near, far) = (self.near as f32, self.far as f32);
        for (d, &w) in self.depth.iter_mut().zip(&self.inv_z) {
            // Clipping keeps 1/z inside [1/far, 1/near] up to rounding; clamp that away.
            *d = if w > 0.0 { (1.0 / w).clamp(near, far) } else { 0.0 };
        }
        if self.depth_noise_std > 0.0 {
            let s = self.depth_noise_std;
            for d in self.depth.iter_mut().filter(|d| **d > 0.0) {
                let n: f32 = StandardNormal.sample(&mut self.rng);
                *d = (*d + s * n).max(near);
            }
        }
        if self.color_noise_std > 0.0 {
            let s = self.color_noise_std;
            for (px, &d) in self.rgb.chunks_exact_mut(3).zip(&self.depth) {
                if d > 0.0 {
                    for c in px {
                        let n: f32 = StandardNormal.sample(&mut self.rng);
                        *c = (*c as f32 + s * n).round().clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
    }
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
