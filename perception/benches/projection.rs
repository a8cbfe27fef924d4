//! Projection of one 640 × 480 frame (tilted camera, one box): fast path vs naive per-point.

#[path = "../tests/support/render.rs"]
mod render;

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::messages::WorkspaceBounds;
use perception::{project_naive, Heightmap, Projector};

fn bench(c: &mut Criterion) {
    let (h, payload, _) = render::tilted_scene();
    let ws = WorkspaceBounds::DEFAULT;
    let mut projector = Projector::new();
    let mut out = Heightmap::zeros(0, 0);
    c.bench_function("project_640x480_fast", |b| {
        b.iter(|| {
            projector
                .project_into(&h, &payload, &ws, 0.002, &mut out)
                .unwrap()
        })
    });
    c.bench_function("project_640x480_naive", |b| {
        b.iter(|| project_naive(&h, &payload, &ws, 0.002).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
