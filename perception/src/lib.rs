//! The perception process: camera frames in, colour and depth heightmaps out.
//!
//! [`project`] is the projection itself (pure, unit-tested); [`PerceptionNode`] is the
//! per-frame handler (validation, stamps); [`serve`] wires it to the bus and [`run`] is the
//! process entry point used by `main.rs`.

pub mod project;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::prelude::*;
use ipc_types::config::Config;
use ipc_types::messages::{
    FrameHeader, HeightmapHeader, HeightmapLayout, MessageError, ProcessKind, WorkspaceBounds,
};
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{write_bytes, Bus, TransportError};

pub use project::{project, project_naive, Heightmap, Projector};

/// Turns frames into heightmap messages; holds the reusable buffers.
pub struct PerceptionNode {
    projector: Projector,
    heightmap: Heightmap,
    workspace: WorkspaceBounds,
    cell_m: f64,
}

impl PerceptionNode {
    pub fn new(workspace: WorkspaceBounds, cell_m: f64) -> Self {
        Self {
            projector: Projector::new(),
            heightmap: Heightmap::zeros(0, 0),
            workspace,
            cell_m,
        }
    }

    pub fn from_config(config: &Config) -> Self {
        Self::new(config.workspace.bounds, config.workspace.cell_m)
    }

    /// Projects a frame; returns the heightmap header (stamps copied, the heightmap stamp not
    /// yet set) and the heightmap, or the fault that makes the frame unusable.
    pub fn handle(
        &mut self,
        frame: &FrameHeader,
        payload: &[u8],
    ) -> Result<(HeightmapHeader, &Heightmap), MessageError> {
        self.projector.project_into(
            frame,
            payload,
            &self.workspace,
            self.cell_m,
            &mut self.heightmap,
        )?;
        let header = HeightmapHeader {
            source_frame_id: frame.frame_id,
            trigger_id: frame.trigger_id,
            stamps: frame.stamps,
            workspace: self.workspace,
            cell_m: self.cell_m,
            rows: self.heightmap.rows as u32,
            cols: self.heightmap.cols as u32,
        };
        Ok((header, &self.heightmap))
    }
}

/// Counts of what [`serve`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeStats {
    pub published: u64,
    pub dropped: u64,
}

/// Serves frames → heightmaps on `bus` until SIGINT/SIGTERM or until `stop` is set (checked
/// every 50 ms). Malformed frames are dropped with a warning naming the fault.
pub fn serve(bus: &Bus, config: &Config, stop: &AtomicBool) -> anyhow::Result<ServeStats> {
    let mut node = PerceptionNode::from_config(config);
    let ws = config.workspace.bounds;
    let layout = HeightmapLayout::new(
        ws.rows(config.workspace.cell_m),
        ws.cols(config.workspace.cell_m),
    );
    let frames = bus.slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)?;
    let heightmaps = bus.slice_outbox::<HeightmapHeader>(&services::HEIGHTMAP, layout.total_len)?;
    let heartbeat = bus.start_heartbeat(
        ProcessKind::Perception,
        Duration::from_millis(config.supervisor.heartbeat_period_ms),
    )?;
    let delay = config.injected_delay(ProcessKind::Perception.name());
    let waitset = bus.waitset()?;
    let frame_guard = waitset.attach_notification(frames.listener())?;
    let _tick = waitset.attach_interval(Duration::from_millis(50))?;
    heartbeat.set_ready();
    heartbeat.watch_main_loop(
        config.main_loop_stall_limit(),
        config.injected_hang(ProcessKind::Perception.name()),
    );
    tracing::info!(service = frames.service(), "perception ready");

    let mut stats = ServeStats::default();
    let mut fatal: Option<anyhow::Error> = None;
    let result = waitset.wait_and_process(|id| {
        heartbeat.progress();
        if stop.load(Ordering::Relaxed) {
            return CallbackProgression::Stop;
        }
        if !id.has_event_from(&frame_guard) {
            return CallbackProgression::Continue;
        }
        frames.drain_events();
        loop {
            let sample = match frames.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    fatal = Some(e.into());
                    return CallbackProgression::Stop;
                }
            };
            let frame = *sample.user_header();
            match node.handle(&frame, sample.payload()) {
                Err(fault) => {
                    stats.dropped += 1;
                    tracing::warn!(frame_id = frame.frame_id, "dropped camera frame: {fault}");
                }
                Ok((mut header, map)) => {
                    drop(sample);
                    if !delay.is_zero() {
                        std::thread::sleep(delay);
                    }
                    header.stamps.heightmap_published_ns = monotonic_ns();
                    if let Err(e) = publish(&heightmaps, header, map) {
                        fatal = Some(e.into());
                        return CallbackProgression::Stop;
                    }
                    stats.published += 1;
                    heartbeat.count_handled();
                }
            }
        }
        CallbackProgression::Continue
    });
    if let Some(e) = fatal {
        return Err(e);
    }
    let result = result.map_err(|e| anyhow::anyhow!("perception waitset failed: {e:?}"))?;
    tracing::info!(?result, ?stats, "perception stopping");
    Ok(stats)
}

fn publish(
    outbox: &ipc_types::transport::SliceOutbox<HeightmapHeader>,
    header: HeightmapHeader,
    map: &Heightmap,
) -> Result<(), TransportError> {
    let layout = HeightmapLayout::new(map.rows, map.cols);
    outbox.send_with::<TransportError>(header, layout.total_len, |_, out| {
        let (color, rest) = out.split_at_mut(map.color.len());
        write_bytes(color, &map.color);
        let (pad, depth) = rest.split_at_mut(layout.depth_offset - map.color.len());
        write_bytes(pad, &[0u8; 4][..pad.len()]);
        write_bytes(depth, ipc_types::transport::f32_as_bytes(&map.depth));
        Ok(())
    })
}

/// The perception process: opens the bus on the config's prefix and serves until signalled.
pub fn run(config: Config) -> anyhow::Result<()> {
    let bus = Bus::open(&config.deployment.prefix, "perception")?;
    bus.cleanup_dead_nodes();
    let stop = AtomicBool::new(false);
    serve(&bus, &config, &stop)?;
    Ok(())
}
