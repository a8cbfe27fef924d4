//! The perception stage's handler: camera frames in, heightmaps out, both read and written in
//! shared memory.

use std::sync::atomic::AtomicBool;

use ipc_types::config::Config;
use ipc_types::messages::ProcessKind;
use ipc_types::services;
use ipc_types::stage::{open_process_bus, Inputs, StageRunner};
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{Bus, Receive, TransportError};

use crate::node::PerceptionNode;

/// Counts of what [`serve`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeStats {
    pub published: u64,
    pub dropped: u64,
}

/// Serves frames → heightmaps on `bus` until SIGINT/SIGTERM or until `stop` is set.
/// Malformed frames are dropped with a warning naming the fault.
pub fn serve(bus: &Bus, config: &Config, stop: &AtomicBool) -> anyhow::Result<ServeStats> {
    let runner = StageRunner::start(bus, config, ProcessKind::Perception)?;
    let mut node = PerceptionNode::from_config(config);
    let frames = bus.slice_inbox(&services::CAMERA_FRAME)?;
    let heightmaps = bus.slice_outbox(&services::HEIGHTMAP, node.layout().total_len)?;
    let mut stats = ServeStats::default();
    let inputs = Inputs::new().on(&frames, |node: &mut PerceptionNode, cx| {
        while let Some(sample) = frames.receive()? {
            let (frame, payload) = (*sample.user_header(), sample.payload());
            match node.scan(&frame, payload) {
                Err(fault) => {
                    stats.dropped += 1;
                    tracing::warn!(frame_id = frame.frame_id, "dropped camera frame: {fault}");
                }
                Ok(header) => {
                    cx.apply_injected_delay();
                    let len = node.layout().total_len;
                    heightmaps.send_with::<TransportError>(header, len, |h, out| {
                        node.write(&frame, payload, h, out)?;
                        h.stamps.heightmap_published_ns = monotonic_ns();
                        Ok(())
                    })?;
                    stats.published += 1;
                    cx.count_handled();
                }
            }
        }
        Ok(())
    });
    runner.serve(&mut node, inputs, stop)?;
    tracing::info!(?stats, "perception stopped");
    Ok(stats)
}

/// The perception process: opens the bus on the config's prefix and serves until signalled.
pub fn run(config: Config) -> anyhow::Result<()> {
    let bus = open_process_bus(&config, ProcessKind::Perception)?;
    serve(&bus, &config, &AtomicBool::new(false))?;
    Ok(())
}
