//! The perception server in-process over a private bus: malformed frames are dropped and the
//! next good frame is answered.

mod support;

use ipc_types::Receive;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ipc_types::config::Config;
use ipc_types::messages::{FrameHeader, HeightmapHeader, HeightmapLayout};
use ipc_types::services;
use ipc_types::transport::{bytes_as_f32, Bus};
use support::render::tilted_scene;

#[test]
fn malformed_frames_are_dropped_and_the_next_good_one_is_processed() {
    let mut config = Config::default();
    config.deployment.prefix = format!("pt{}", std::process::id());
    let prefix = config.deployment.prefix.clone();
    let stop = AtomicBool::new(false);
    let (good, payload, b) = tilted_scene();

    std::thread::scope(|s| {
        let server = s.spawn(|| {
            let bus = Bus::open(&prefix, "perception").unwrap();
            perception::serve(&bus, &config, &stop)
        });
        let bus = Bus::open(&prefix, "test-camera").unwrap();
        let maps = bus
            .slice_inbox::<HeightmapHeader>(&services::HEIGHTMAP)
            .unwrap();
        let frames = bus
            .slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, payload.len())
            .unwrap();
        let layout = ipc_types::messages::FrameLayout::new(640, 480);
        let send = |h: FrameHeader, p: &[u8]| {
            let (c, d) = p.split_at(layout.depth_offset.min(p.len()));
            frames
                .send_parts(h, &[&c[..c.len().min(layout.color_len())], d])
                .unwrap();
        };
        // Warm up until the server is subscribed (no history on the frame topic).
        let mut warm = None;
        for _ in 0..100 {
            send(good, &payload);
            if let Some(m) = maps.receive_timeout(Duration::from_millis(100)).unwrap() {
                warm = Some(m);
                break;
            }
        }
        assert!(warm.is_some(), "the server answers a good frame");
        drop(warm);
        while maps
            .receive_timeout(Duration::from_millis(200))
            .unwrap()
            .is_some()
        {}

        let mut zero = good;
        zero.width = 0;
        let mut nan_pose = good;
        nan_pose.camera_to_world[7] = f64::NAN;
        let short = &payload[..payload.len() - 8];
        let malformed: [(FrameHeader, &[u8]); 3] =
            [(zero, &payload), (good, short), (nan_pose, &payload)];
        for (k, (mut bad, bad_payload)) in malformed.into_iter().enumerate() {
            bad.frame_id = 100 + k as u64;
            send(bad, bad_payload);
            let mut next = good;
            next.frame_id = 200 + k as u64;
            next.trigger_id = 300 + k as u64;
            next.stamps.capture_ns = 11;
            next.stamps.frame_published_ns = 12;
            send(next, &payload);
            let m = maps
                .receive_timeout(Duration::from_secs(5))
                .unwrap()
                .expect("the good frame after a malformed one is answered");
            let h = *m.user_header();
            assert_eq!(
                h.source_frame_id, next.frame_id,
                "malformed frame {k} produced nothing"
            );
            assert_eq!(h.trigger_id, next.trigger_id);
            assert_eq!((h.stamps.capture_ns, h.stamps.frame_published_ns), (11, 12));
            assert!(h.stamps.heightmap_published_ns > 0);
            let l = h.validate(m.payload().len()).unwrap();
            assert_eq!(l, HeightmapLayout::new(224, 224));
            let depth = bytes_as_f32(&m.payload()[l.depth_offset..]).unwrap();
            let max = depth.iter().cloned().fold(0.0f32, f32::max);
            assert!(
                (max as f64 - b.size[2]).abs() < 0.002,
                "box top in the message: {max}"
            );
        }
        assert!(maps
            .receive_timeout(Duration::from_millis(200))
            .unwrap()
            .is_none());
        stop.store(true, Ordering::Relaxed);
        let stats = server.join().unwrap().unwrap();
        assert_eq!(stats.dropped, 3);
        assert!(stats.published >= 4);
    });
}
