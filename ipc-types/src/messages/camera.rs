//! The camera edge: trigger (controller → camera) and RGB-D frames (camera → perception).

use iceoryx2::prelude::ZeroCopySend;

use super::{bad, color_then_f32, color_then_f32_mut, MessageError, StageStamps};
use crate::transport::{PayloadWriter, TransportError};
/// Request for one camera frame (controller → camera).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct CameraTrigger {
    /// Echoed in the frame header so the requester can match the answer.
    pub trigger_id: u64,
    pub stamp_ns: u64,
}

/// Colour encoding codes of [`FrameHeader::color_encoding`].
pub const COLOR_ENCODING_RGB8: u32 = 1;
/// Depth encoding codes of [`FrameHeader::depth_encoding`]: f32 metres along the optical axis
/// (z of the optical frame, not the ray length); 0, NaN or ∞ = no return.
pub const DEPTH_ENCODING_F32_M: u32 = 1;

/// Header of an RGB-D frame; the payload is `[u8]` laid out by [`FrameLayout`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct FrameHeader {
    /// Increases by one per rendered frame of one camera process.
    pub frame_id: u64,
    /// The [`CameraTrigger::trigger_id`] this frame answers (0: free-running).
    pub trigger_id: u64,
    pub stamps: StageStamps,
    /// Simulated time of the capture (ns since the sim started); 0 on real hardware.
    pub sim_time_ns: u64,
    /// Pinhole intrinsics (pixels).
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera-to-world pose, 4 × 4 row-major (m); see `conventions`.
    pub camera_to_world: [f64; 16],
    pub width: u32,
    pub height: u32,
    pub color_encoding: u32,
    pub depth_encoding: u32,
}

/// Byte layout of a frame payload: RGB8 rows (`width·height·3` bytes), padding to 4 bytes,
/// then f32 depth rows (native endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    pub width: usize,
    pub height: usize,
    pub depth_offset: usize,
    pub total_len: usize,
}

impl FrameLayout {
    pub fn new(width: usize, height: usize) -> Self {
        let color_len = width * height * 3;
        let depth_offset = color_len.div_ceil(4) * 4;
        Self {
            width,
            height,
            depth_offset,
            total_len: depth_offset + width * height * 4,
        }
    }

    pub fn color_len(&self) -> usize {
        self.width * self.height * 3
    }
}

impl FrameHeader {
    /// Checks the header against the payload length: sizes, encodings, intrinsics and pose.
    pub fn validate(&self, payload_len: usize) -> Result<FrameLayout, MessageError> {
        const M: &str = "camera frame";
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(bad(
                M,
                "width×height",
                format!("{}×{}", self.width, self.height),
                "1..=8192 each",
            ));
        }
        if self.color_encoding != COLOR_ENCODING_RGB8 {
            return Err(bad(
                M,
                "color_encoding",
                self.color_encoding,
                COLOR_ENCODING_RGB8,
            ));
        }
        if self.depth_encoding != DEPTH_ENCODING_F32_M {
            return Err(bad(
                M,
                "depth_encoding",
                self.depth_encoding,
                DEPTH_ENCODING_F32_M,
            ));
        }
        for (field, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(M, field, v, "a finite focal length > 0 px"));
            }
        }
        for (field, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(bad(M, field, v, "a finite principal point"));
            }
        }
        if !crate::conventions::pose_is_valid(&self.camera_to_world) {
            return Err(bad(
                M,
                "camera_to_world",
                format!("{:?}", self.camera_to_world),
                "a finite 4×4 pose with last row 0 0 0 1",
            ));
        }
        let layout = FrameLayout::new(self.width as usize, self.height as usize);
        if payload_len != layout.total_len {
            return Err(bad(M, "payload length", payload_len, layout.total_len));
        }
        Ok(layout)
    }
}

/// A camera frame read in place: the validated header and its colour and depth rows as
/// slices of the payload (shared memory when the payload is a received sample).
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    pub header: FrameHeader,
    pub layout: FrameLayout,
    /// RGB8, `width·height·3`, row-major.
    pub color_rgb8: &'a [u8],
    /// Metres along the optical axis, `width·height`, row-major; 0, NaN or ∞ = no return.
    pub depth_m: &'a [f32],
}

impl<'a> FrameView<'a> {
    /// Validates `header` against `payload` ([`FrameHeader::validate`]) and views its parts.
    pub fn parse(header: &FrameHeader, payload: &'a [u8]) -> Result<Self, MessageError> {
        let layout = header.validate(payload.len())?;
        let (color_rgb8, depth_m) = color_then_f32(
            payload,
            layout.color_len(),
            layout.depth_offset,
            "camera frame",
        )?;
        Ok(Self {
            header: *header,
            layout,
            color_rgb8,
            depth_m,
        })
    }
}

impl FrameLayout {
    /// Hands out the colour and depth parts of a payload being written (padding zeroed).
    pub fn parts_mut<'a>(
        &self,
        w: &mut PayloadWriter<'a>,
    ) -> Result<(&'a mut [u8], &'a mut [f32]), TransportError> {
        color_then_f32_mut(w, self.color_len(), self.width * self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good_header() -> FrameHeader {
        FrameHeader {
            fx: 450.0,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            camera_to_world: crate::conventions::look_at(
                [0.5, 0.0, 0.7],
                [0.5, 0.0, 0.0],
                [1.0, 0.0, 0.0],
            ),
            width: 640,
            height: 480,
            color_encoding: COLOR_ENCODING_RGB8,
            depth_encoding: DEPTH_ENCODING_F32_M,
            ..Default::default()
        }
    }

    #[test]
    fn frame_layout_aligns_depth() {
        let l = FrameLayout::new(641, 3);
        assert_eq!(l.depth_offset % 4, 0);
        assert!(l.depth_offset >= 641 * 3 * 3);
        assert_eq!(l.total_len, l.depth_offset + 641 * 3 * 4);
    }

    #[test]
    fn frame_header_accepts_good_and_names_bad_fields() {
        let h = good_header();
        let len = FrameLayout::new(640, 480).total_len;
        assert!(h.validate(len).is_ok());
        let err = h.validate(len - 1).unwrap_err().to_string();
        assert!(err.contains("payload length"), "{err}");
        let mut z = h;
        z.width = 0;
        assert!(z.validate(0).unwrap_err().to_string().contains("width"));
        let mut p = h;
        p.camera_to_world[5] = f64::NAN;
        assert!(p
            .validate(len)
            .unwrap_err()
            .to_string()
            .contains("camera_to_world"));
        let mut f = h;
        f.fx = -1.0;
        assert!(f.validate(len).unwrap_err().to_string().contains("fx"));
    }

    #[test]
    fn frame_view_reads_the_parts_in_place_and_refuses_a_bad_length() {
        let h = FrameHeader {
            width: 3,
            height: 2,
            ..good_header()
        };
        let layout = FrameLayout::new(3, 2);
        let mut payload = vec![0u8; layout.total_len + 4];
        payload[..18].copy_from_slice(&[7; 18]);
        let depth: Vec<u8> = (0..6)
            .flat_map(|i| (i as f32 * 0.5).to_ne_bytes())
            .collect();
        payload[layout.depth_offset..layout.total_len].copy_from_slice(&depth);
        // An 8-byte aligned start, as shared memory payloads are.
        let words: Vec<u64> = payload
            .chunks(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b[..c.len()].copy_from_slice(c);
                u64::from_ne_bytes(b)
            })
            .collect();
        let aligned: &[u8] = bytemuck::cast_slice(&words);
        let v = FrameView::parse(&h, &aligned[..layout.total_len]).unwrap();
        assert_eq!(v.color_rgb8, &[7; 18]);
        assert_eq!(v.depth_m, &[0.0, 0.5, 1.0, 1.5, 2.0, 2.5]);
        let e = FrameView::parse(&h, &aligned[..layout.total_len + 4]).unwrap_err();
        assert!(e.to_string().contains("payload length"), "{e}");
    }
}
