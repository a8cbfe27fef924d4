//! The heightmap edge (perception → inference, controller).

use iceoryx2::prelude::ZeroCopySend;

use super::{bad, MessageError, StageStamps, WorkspaceBounds};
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

/// A heightmap read in place: the validated header and its colour and height cells as slices
/// of the payload.
#[derive(Debug, Clone, Copy)]
pub struct HeightmapView<'a> {
    pub header: HeightmapHeader,
    pub layout: HeightmapLayout,
    /// RGB8, `rows·cols·3`, row-major, row 0 at `y_min`.
    pub color_rgb8: &'a [u8],
    /// Metres above the table, `rows·cols`; 0 = empty.
    pub height_m: &'a [f32],
}

impl<'a> HeightmapView<'a> {
    /// Validates `header` against `payload` ([`HeightmapHeader::validate`]) and views its parts.
    pub fn parse(header: &HeightmapHeader, payload: &'a [u8]) -> Result<Self, MessageError> {
        let layout = header.validate(payload.len())?;
        let height_m = bytemuck::try_cast_slice(&payload[layout.depth_offset..]).map_err(|e| {
            bad(
                "heightmap",
                "payload alignment",
                format!("{e:?}"),
                "f32 heights on a 4-byte boundary",
            )
        })?;
        Ok(Self {
            header: *header,
            layout,
            color_rgb8: &payload[..layout.rows * layout.cols * 3],
            height_m,
        })
    }
}

impl HeightmapLayout {
    /// Hands out the colour and height parts of a payload being written (padding zeroed).
    pub fn parts_mut<'a>(
        &self,
        w: &mut PayloadWriter<'a>,
    ) -> Result<(&'a mut [u8], &'a mut [f32]), TransportError> {
        let color = w.bytes(self.rows * self.cols * 3)?;
        w.align(4)?;
        let height = w.f32s(self.rows * self.cols)?;
        Ok((color, height))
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
