//! A 640 × 480 RGB-D frame (2.15 MB) through iceoryx2: loan, fill, send, receive — beside a
//! memcpy of the same bytes. `qpick bench` measures the same transfer across two processes.
use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::messages::{FrameHeader, FrameLayout};
use ipc_types::services;
use ipc_types::transport::{Bus, Receive, TransportError};

fn bench(c: &mut Criterion) {
    let layout = FrameLayout::new(640, 480);
    let bytes = vec![7u8; layout.total_len];
    let prefix = format!("bench{}", std::process::id());
    let bus = Bus::open(&prefix, "bench").expect("bus");
    let inbox = bus
        .slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)
        .expect("inbox");
    let outbox = bus
        .slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, layout.total_len)
        .expect("outbox");
    c.bench_function("ipc frame 2.15 MB: loan + fill + send + receive", |b| {
        b.iter(|| {
            outbox
                .send_with::<TransportError>(FrameHeader::default(), bytes.len(), |_, out| {
                    out.put(&bytes)
                })
                .expect("send");
            let s = inbox.receive().expect("receive").expect("a sample");
            std::hint::black_box(s.payload().len());
        })
    });
    c.bench_function(
        "ipc 64-byte sample: loan + send + receive (per-message cost)",
        |b| {
            b.iter(|| {
                outbox
                    .send_with::<TransportError>(FrameHeader::default(), 64, |_, out| {
                        out.put(&bytes[..64])
                    })
                    .expect("send");
                let s = inbox.receive().expect("receive").expect("a sample");
                std::hint::black_box(s.payload().len());
            })
        },
    );
    let mut dst = vec![0u8; bytes.len()];
    c.bench_function("memcpy 2.15 MB", |b| {
        b.iter(|| {
            dst.copy_from_slice(std::hint::black_box(&bytes));
            std::hint::black_box(&dst);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
