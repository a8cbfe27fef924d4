//! The inference server in-process over a private bus: a heightmap is answered with a proposal
//! inside the workspace carrying every Q-map, and a transition with an acknowledgement.

use ipc_types::Receive;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use inference::InferenceNode;
use ipc_types::config::Config;
use ipc_types::messages::{
    HeightmapHeader, HeightmapLayout, ProposalHeader, Transition, TransitionAck, WorkspaceBounds,
};
use ipc_types::services;
use ipc_types::transport::{
    bytes_as_f32, f32_as_bytes, Bus, Inbox, Outbox, SliceInbox, SliceOutbox,
};

fn heightmap_message(config: &Config, frame_id: u64) -> (HeightmapHeader, Vec<u8>) {
    let ws = config.workspace.bounds;
    let cell = config.workspace.cell_m;
    let (rows, cols) = (ws.rows(cell), ws.cols(cell));
    let layout = HeightmapLayout::new(rows, cols);
    let mut payload = vec![0u8; layout.total_len];
    let mut depth = vec![0f32; rows * cols];
    for r in 20..40 {
        for c in 30..44 {
            depth[r * cols + c] = 0.04;
            payload[(r * cols + c) * 3] = 200;
        }
    }
    payload[layout.depth_offset..].copy_from_slice(f32_as_bytes(&depth));
    let header = HeightmapHeader {
        source_frame_id: frame_id,
        trigger_id: frame_id + 50,
        workspace: ws,
        cell_m: cell,
        rows: rows as u32,
        cols: cols as u32,
        ..Default::default()
    };
    (header, payload)
}

fn small_config(tag: &str) -> Config {
    let mut config = Config::default();
    config.deployment.prefix = format!("it{tag}{}", std::process::id());
    // A 64 × 64-cell workspace keeps the test fast; the shipped one is 224 × 224.
    config.workspace.bounds = WorkspaceBounds {
        x_max_m: 0.276 + 0.128,
        y_max_m: -0.224 + 0.128,
        ..WorkspaceBounds::DEFAULT
    };
    config
}

#[test]
fn handler_answers_a_heightmap_with_a_proposal_inside_the_workspace() {
    let mut config = small_config("h");
    config.learning.enabled = false;
    let mut node = InferenceNode::new(&config).unwrap();
    let (mut header, payload) = heightmap_message(&config, 7);
    header.stamps.capture_ns = 5;
    let (p, q) = node.handle_heightmap(&header, &payload).unwrap();
    let ws = config.workspace.bounds;
    assert_eq!(
        (p.source_frame_id, p.trigger_id, p.stamps.capture_ns),
        (7, 57, 5)
    );
    assert!(
        ws.contains_xy(p.position_m[0], p.position_m[1]),
        "{:?}",
        p.position_m
    );
    assert_eq!((p.rows, p.cols, p.num_rotations), (64, 64, 16));
    assert_eq!(
        q.get(
            p.primitive as usize,
            p.rotation_index as usize,
            p.row as usize,
            p.col as usize
        ),
        p.q
    );
    assert_eq!(p.qmaps_len(), q.values.len() * 4);
    // A corrupt message is an error, not a panic.
    assert!(node.handle_heightmap(&header, &payload[1..]).is_err());
}

#[test]
fn server_answers_heightmaps_and_acknowledges_transitions_over_the_bus() {
    let config = small_config("b");
    with_server(&config, |bus| {
        let acks: Inbox<TransitionAck> = bus.inbox(&services::TRANSITION_ACK).unwrap();
        let (header, payload) = heightmap_message(&config, 1);
        let ControllerPorts {
            proposals,
            maps,
            transitions,
        } = ControllerPorts::open(bus, payload.len());
        let mut got = None;
        for _ in 0..100 {
            maps.send_parts(
                header,
                &[
                    &payload[..64 * 64 * 3],
                    &payload[HeightmapLayout::new(64, 64).depth_offset..],
                ],
            )
            .unwrap();
            if let Some(p) = proposals
                .receive_timeout(Duration::from_millis(300))
                .unwrap()
            {
                got = Some(p);
                break;
            }
        }
        let sample = got.expect("a proposal comes back");
        let p = *sample.user_header();
        assert_eq!(p.source_frame_id, 1);
        assert!(p.stamps.qmaps_published_ns > 0);
        assert!(config
            .workspace
            .bounds
            .contains_xy(p.position_m[0], p.position_m[1]));
        let q = bytes_as_f32(sample.payload()).unwrap();
        assert_eq!(q.len(), 16 * 64 * 64);
        assert_eq!(
            q[((p.rotation_index * 64 + p.row) * 64 + p.col) as usize],
            p.q
        );
        drop(sample);
        while proposals
            .receive_timeout(Duration::from_millis(200))
            .unwrap()
            .is_some()
        {}

        // Learning is on by default (no session: in memory only).
        let t = Transition {
            iteration: 0,
            frame_id_s: 1,
            frame_id_s_next: 1,
            reward: 1.0,
            next_max_q: 0.2,
            ..Default::default()
        };
        let mut acked = None;
        for _ in 0..50 {
            transitions.send(t).unwrap();
            if let Some(a) = acks.receive_timeout(Duration::from_millis(300)).unwrap() {
                acked = Some(a);
                break;
            }
        }
        assert_eq!(acked.expect("an acknowledgement").persisted_through, 1);
        // Resends of iteration 0 are duplicates; training happens once.
        let mut last = None;
        while let Some(a) = acks.receive_timeout(Duration::from_millis(1500)).unwrap() {
            last = Some(a);
        }
        let last = last.expect("an acknowledgement after training");
        assert_eq!(last.persisted_through, 1);
        assert_eq!(
            last.trained_updates, 1,
            "one update: the transition (nothing else to replay)"
        );
    });
}

#[test]
fn a_heightmap_is_answered_only_after_the_transitions_published_before_it_are_trained() {
    let config = small_config("d");
    with_server(&config, |bus| {
        let (header, payload) = heightmap_message(&config, 1);
        let ControllerPorts {
            proposals,
            maps,
            transitions,
        } = ControllerPorts::open(bus, payload.len());
        let parts = [
            &payload[..64 * 64 * 3],
            &payload[HeightmapLayout::new(64, 64).depth_offset..],
        ];
        let send_frame = |frame_id: u64| {
            let h = HeightmapHeader {
                source_frame_id: frame_id,
                ..header
            };
            maps.send_parts(h, &parts).unwrap();
        };
        // Each answer's frame and Q-maps, in order.
        let answers = |n: usize| {
            let mut got = Vec::new();
            while got.len() < n {
                let sample = proposals
                    .receive_timeout(Duration::from_secs(30))
                    .unwrap()
                    .expect("an answer");
                let q = bytes_as_f32(sample.payload()).unwrap().to_vec();
                got.push((sample.user_header().source_frame_id, q));
            }
            got
        };
        // Until the server listens, heightmaps may be lost: resend frame 1 until answered.
        let mut first = None;
        for _ in 0..100 {
            send_frame(1);
            if let Some(sample) = proposals
                .receive_timeout(Duration::from_millis(300))
                .unwrap()
            {
                first = Some(bytes_as_f32(sample.payload()).unwrap().to_vec());
                break;
            }
        }
        let untrained = first.expect("frame 1 answered");
        while proposals
            .receive_timeout(Duration::from_millis(200))
            .unwrap()
            .is_some()
        {}
        // While the server works on frame 2, the controller publishes the transition of frame 1
        // and then frame 3 (the order of a real iteration): frame 3 is answered after training
        // on it, although it was waiting in the inbox when frame 2's answer went out.
        send_frame(2);
        transitions
            .send(Transition {
                iteration: 0,
                frame_id_s: 1,
                frame_id_s_next: 1,
                reward: 1.0,
                next_max_q: 0.2,
                ..Default::default()
            })
            .unwrap();
        send_frame(3);
        let got = answers(2);
        assert_eq!((got[0].0, got[1].0), (2, 3));
        assert!(
            got[1].1 != untrained,
            "frame 3 answered with the weights from before the transition published ahead of it"
        );
    });
}

/// Runs `body` with a bus of its own against the inference server on `config`'s prefix,
/// served from a scoped thread; the server stops when `body` returns or panics.
fn with_server(config: &Config, body: impl FnOnce(&Bus)) {
    let prefix = &config.deployment.prefix;
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        let server = s.spawn(|| {
            let bus = Bus::open(prefix, "inference").unwrap();
            inference::serve(&bus, config, &stop)
        });
        {
            let _stop_on_exit = StopOnDrop(&stop);
            body(&Bus::open(prefix, "test-controller").unwrap());
        }
        server.join().unwrap().unwrap();
    });
}

/// The controller's side of the inference server's topics.
struct ControllerPorts {
    proposals: SliceInbox<ProposalHeader>,
    maps: SliceOutbox<HeightmapHeader>,
    transitions: Outbox<Transition>,
}

impl ControllerPorts {
    fn open(bus: &Bus, heightmap_len: usize) -> Self {
        Self {
            proposals: bus.slice_inbox(&services::PROPOSAL).unwrap(),
            maps: bus
                .slice_outbox(&services::HEIGHTMAP, heightmap_len)
                .unwrap(),
            transitions: bus.outbox(&services::TRANSITION).unwrap(),
        }
    }
}

/// Sets the flag when dropped, so that a panicking test thread still stops the server.
struct StopOnDrop<'a>(&'a AtomicBool);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}
