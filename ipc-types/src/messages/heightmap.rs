//! The heightmap edge (perception → inference, controller).

use iceoryx2::prelude::ZeroCopySend;

use super::{bad, color_then_f32, color_then_f32_mut, MessageError, StageStamps, WorkspaceBounds};
use crate::transport::{PayloadWriter, TransportError};
/// Header of a heightmap; the payload is `[u8]` laid out by [`HeightmapLayout`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct HeightmapHeader {
    /// The camera frame it was projected from.
    pub source_frame_id: u64,
    pub trigger_id: u64,
    pub stamps: StageStamps,
    pub workspace: WorkspaceBounds,
    /// Cell edge (m).
    pub cell_m: f64,
    pub rows: u32,
    pub cols: u32,
}

/// Byte layout of a heightmap payload: RGB8 colour `rows·cols·3`, pad to 4, then f32 depth
/// (m above the table, 0 = empty), both row-major with row 0 at `y_min`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeightmapLayout {
    pub rows: usize,
    pub cols: usize,
    pub depth_offset: usize,
    pub total_len: usize,
}

impl HeightmapLayout {
    pub fn new(rows: usize, cols: usize) -> Self {
        let color_len = rows * cols * 3;
        let depth_offset = color_len.div_ceil(4) * 4;
        Self {
            rows,
            cols,
            depth_offset,
            total_len: depth_offset + rows * cols * 4,
        }
    }
}

impl HeightmapHeader {
    pub fn validate(&self, payload_len: usize) -> Result<HeightmapLayout, MessageError> {
        const M: &str = "heightmap";
        if self.rows == 0 || self.cols == 0 || self.rows > 4096 || self.cols > 4096 {
            return Err(bad(
                M,
                "rows×cols",
                format!("{}×{}", self.rows, self.cols),
                "1..=4096 each",
            ));
        }
        if !(self.cell_m.is_finite() && self.cell_m > 0.0) {
            return Err(bad(M, "cell_m", self.cell_m, "a finite cell size > 0 m"));
        }
        let layout = HeightmapLayout::new(self.rows as usize, self.cols as usize);
        if payload_len != layout.total_len {
            return Err(bad(M, "payload length", payload_len, layout.total_len));
        }
        Ok(layout)
    }
}

/// A heightmap's cells, borrowed: from a message in place ([`HeightmapView`]) or from an
/// owned [`HeightmapImage`]. RGB8 colour and f32 heights (m above the table, 0 = empty),
/// row-major, row 0 at `y_min`.
#[derive(Debug, Clone, Copy)]
pub struct HeightmapRef<'a> {
    pub rows: usize,
    pub cols: usize,
    /// `rows·cols·3` bytes.
    pub color: &'a [u8],
    /// `rows·cols` heights (m).
    pub depth: &'a [f32],
}

/// An owned heightmap: perception's output buffers, the learner's stored states.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightmapImage {
    pub rows: usize,
    pub cols: usize,
    /// `rows·cols·3` bytes.
    pub color: Vec<u8>,
    /// `rows·cols` heights (m), 0 = empty.
    pub depth: Vec<f32>,
}

impl HeightmapImage {
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self::uniform(rows, cols, 0, 0.0)
    }

    /// One grey level and one height (m) everywhere.
    pub fn uniform(rows: usize, cols: usize, grey: u8, depth_m: f32) -> Self {
        Self {
            rows,
            cols,
            color: vec![grey; rows * cols * 3],
            depth: vec![depth_m; rows * cols],
        }
    }

    pub fn depth_at(&self, row: usize, col: usize) -> f32 {
        self.depth[row * self.cols + col]
    }

    pub fn view(&self) -> HeightmapRef<'_> {
        HeightmapRef {
            rows: self.rows,
            cols: self.cols,
            color: &self.color,
            depth: &self.depth,
        }
    }
}

/// A heightmap message read in place: the validated header and its cells as slices of the
/// payload.
#[derive(Debug, Clone, Copy)]
pub struct HeightmapView<'a> {
    pub header: HeightmapHeader,
    pub layout: HeightmapLayout,
    pub cells: HeightmapRef<'a>,
}

impl<'a> HeightmapView<'a> {
    /// Validates `header` against `payload` ([`HeightmapHeader::validate`]) and views its parts.
    pub fn parse(header: &HeightmapHeader, payload: &'a [u8]) -> Result<Self, MessageError> {
        let layout = header.validate(payload.len())?;
        let cells = layout.rows * layout.cols;
        let (color, depth) = color_then_f32(payload, 3 * cells, layout.depth_offset, "heightmap")?;
        Ok(Self {
            header: *header,
            layout,
            cells: HeightmapRef {
                rows: layout.rows,
                cols: layout.cols,
                color,
                depth,
            },
        })
    }
}

impl HeightmapLayout {
    /// Hands out the colour and height parts of a payload being written (padding zeroed).
    pub fn parts_mut<'a>(
        &self,
        w: &mut PayloadWriter<'a>,
    ) -> Result<(&'a mut [u8], &'a mut [f32]), TransportError> {
        color_then_f32_mut(w, self.rows * self.cols * 3, self.rows * self.cols)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heightmap_header_checks_length() {
        let h = HeightmapHeader {
            rows: 224,
            cols: 224,
            cell_m: 0.002,
            ..Default::default()
        };
        let l = HeightmapLayout::new(224, 224);
        assert!(h.validate(l.total_len).is_ok());
        assert!(h.validate(l.total_len + 4).is_err());
    }
}
