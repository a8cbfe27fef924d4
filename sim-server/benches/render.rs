//! One 640 × 480 RGB-D frame of the default camera over the table, 30 blocks and a few arm-like
//! links: `cargo bench -p sim-server --bench render`.

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::config::CameraConfig;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::shape::{ConvexPolyhedron, Cuboid, Cylinder, RoundCuboid, Shape};
use sim_server::objects::COLORS;
use sim_server::render::{mesh_from_shape, RenderInstance, RenderMesh, Renderer};

fn prism() -> ConvexPolyhedron {
    // Triangular prism 0.093 (base) × 0.05 (length) × 0.049 (height), centred.
    let (hx, hy, hz) = (0.0465, 0.025, 0.0245);
    let pts: Vec<Vector> = [-hy, hy]
        .iter()
        .flat_map(|&y| {
            [
                Vector::new(-hx, y, -hz),
                Vector::new(hx, y, -hz),
                Vector::new(0.0, y, hz),
            ]
        })
        .collect();
    ConvexPolyhedron::from_convex_hull(&pts).expect("prism hull")
}

/// Meshes and poses of a cluttered scene: (mesh, pose) pairs.
fn scene() -> Vec<(RenderMesh, Pose)> {
    let mut rng = SmallRng::seed_from_u64(7);
    let mut out = Vec::new();
    let table = Cuboid::new(Vector::new(0.6, 0.6, 0.02));
    out.push((
        mesh_from_shape(&table, [120, 110, 100]).expect("table"),
        Pose::from_translation(Vector::new(0.5, 0.0, -0.02)),
    ));
    let shapes: Vec<Box<dyn Shape>> = vec![
        Box::new(Cuboid::new(Vector::new(0.025, 0.025, 0.025))),
        Box::new(Cuboid::new(Vector::new(0.05, 0.025, 0.025))),
        Box::new(Cuboid::new(Vector::new(0.05, 0.025, 0.0125))),
        Box::new(RoundCuboid {
            inner_shape: Cuboid::new(Vector::new(0.024, 0.024, 0.049)),
            border_radius: 0.001,
        }),
        Box::new(Cuboid::new(Vector::new(0.025, 0.025, 0.0125))),
        Box::new(Cylinder::new(0.025, 0.0225)),
        Box::new(prism()),
        Box::new(Cylinder::new(0.0125, 0.0305)),
    ];
    for i in 0..30 {
        let shape = &shapes[i % shapes.len()];
        let mesh = mesh_from_shape(shape.as_ref(), COLORS[i % COLORS.len()]).expect("block");
        let t = Vector::new(
            rng.random_range(0.3..0.7),
            rng.random_range(-0.2..0.2),
            rng.random_range(0.02..0.08),
        );
        let r = Rotation::from_euler(
            rapier3d::glamx::glam::EulerRot::XYZ,
            rng.random_range(-3.2..3.2),
            rng.random_range(-3.2..3.2),
            rng.random_range(-3.2..3.2),
        );
        out.push((mesh, Pose::from_parts(t, r)));
    }
    // Arm-like links reaching into the view.
    let link = |hx: f32, hy: f32, hz: f32, t: [f32; 3]| {
        (
            mesh_from_shape(&Cuboid::new(Vector::new(hx, hy, hz)), [200, 200, 205]).expect("link"),
            Pose::from_translation(Vector::from_array(t)),
        )
    };
    out.push(link(0.2, 0.04, 0.04, [0.2, 0.15, 0.35]));
    out.push(link(0.04, 0.04, 0.12, [0.4, 0.15, 0.3]));
    out.push(link(0.03, 0.05, 0.03, [0.4, 0.1, 0.18]));
    out.push(link(0.01, 0.01, 0.03, [0.4, 0.06, 0.13]));
    out.push(link(0.01, 0.01, 0.03, [0.4, 0.14, 0.13]));
    out
}

fn bench_render(c: &mut Criterion) {
    let scene = scene();
    let instances: Vec<RenderInstance> = scene
        .iter()
        .map(|(mesh, pose)| RenderInstance { mesh, pose: *pose })
        .collect();
    let triangles: usize = scene.iter().map(|(m, _)| m.indices.len()).sum();
    eprintln!(
        "scene: {} instances, {triangles} triangles",
        instances.len()
    );
    let mut renderer = Renderer::new(&CameraConfig::default());
    c.bench_function("render_640x480_table_30_blocks_arm", |b| {
        b.iter(|| {
            let (rgb, depth) = renderer.render(&instances);
            std::hint::black_box((rgb[0], depth[0]));
        })
    });
    let noisy = CameraConfig {
        depth_noise_std_m: 0.002,
        color_noise_std: 2.0,
        ..CameraConfig::default()
    };
    let mut renderer = Renderer::new(&noisy);
    c.bench_function("render_640x480_with_noise", |b| {
        b.iter(|| {
            let (rgb, depth) = renderer.render(&instances);
            std::hint::black_box((rgb[0], depth[0]));
        })
    });
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
