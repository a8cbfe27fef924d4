//! The per-frame work of perception: validate, project, and write the heightmap message.

use ipc_types::config::Config;
use ipc_types::messages::{
    FrameHeader, FrameLayout, HeightmapHeader, HeightmapLayout, MessageError, WorkspaceBounds,
};
use ipc_types::transport::{PayloadWriter, TransportError};

use crate::project::Projector;

/// Turns frames into heightmap messages; holds the reusable projection buffers.
pub struct PerceptionNode {
    projector: Projector,
    workspace: WorkspaceBounds,
    cell_m: f64,
}

impl PerceptionNode {
    pub fn new(workspace: WorkspaceBounds, cell_m: f64) -> Self {
        Self {
            projector: Projector::new(),
            workspace,
            cell_m,
        }
    }

    pub fn from_config(config: &Config) -> Self {
        Self::new(config.workspace.bounds, config.workspace.cell_m)
    }

    /// The payload layout of the heightmaps this node publishes.
    pub fn layout(&self) -> HeightmapLayout {
        HeightmapLayout::new(
            self.workspace.rows(self.cell_m),
            self.workspace.cols(self.cell_m),
        )
    }

    /// Scans a received frame in place; returns the heightmap header (stamps copied, the
    /// heightmap stamp not yet set), or the fault that makes the frame unusable.
    pub fn scan(
        &mut self,
        frame: &FrameHeader,
        payload: &[u8],
    ) -> Result<HeightmapHeader, MessageError> {
        let (rows, cols) = self
            .projector
            .scan(frame, payload, &self.workspace, self.cell_m)?;
        Ok(HeightmapHeader {
            source_frame_id: frame.frame_id,
            trigger_id: frame.trigger_id,
            stamps: frame.stamps,
            workspace: self.workspace,
            cell_m: self.cell_m,
            rows: rows as u32,
            cols: cols as u32,
        })
    }

    /// Writes the scanned heightmap into a message being sent; `frame` and `payload` are the
    /// scanned frame's (its colour is read in place).
    pub fn write(
        &self,
        frame: &FrameHeader,
        payload: &[u8],
        header: &HeightmapHeader,
        out: &mut PayloadWriter,
    ) -> Result<(), TransportError> {
        let frame_color =
            &payload[..FrameLayout::new(frame.width as usize, frame.height as usize).color_len()];
        let (color, height) =
            HeightmapLayout::new(header.rows as usize, header.cols as usize).parts_mut(out)?;
        self.projector.write_cells(frame_color, color, height);
        Ok(())
    }
}
