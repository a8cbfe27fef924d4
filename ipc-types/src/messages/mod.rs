//! Every message of the system, one file per edge of the process graph. All are `#[repr(C)]`,
//! `ZeroCopySend`, fixed-size and free of pointers; large images travel as a byte slice behind
//! a header, laid out by the `*Layout` helpers so that producer and consumer agree on offsets,
//! and read in place through the `*View` decoders.

mod camera;
mod health;
mod heightmap;
mod learner;
mod proposal;
mod robot;
mod sim;

pub use camera::*;
pub use health::*;
pub use heightmap::*;
pub use learner::*;
pub use proposal::*;
pub use robot::*;
pub use sim::*;

use iceoryx2::prelude::ZeroCopySend;

use crate::transport::{PayloadWriter, TransportError};

/// Stage stamps (monotonic ns) of everything derived from one camera frame; 0 = not passed yet.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct StageStamps {
    /// Exposure time of the camera frame (sim: when the scene was rendered).
    pub capture_ns: u64,
    /// When sim-server (or a camera driver) published the frame.
    pub frame_published_ns: u64,
    /// When perception published the heightmap.
    pub heightmap_published_ns: u64,
    /// When inference published the Q-maps and proposal.
    pub qmaps_published_ns: u64,
    /// When the controller received the proposal.
    pub proposal_received_ns: u64,
    /// When the controller sent the first servo set-point of the resulting motion.
    pub first_setpoint_ns: u64,
}

impl StageStamps {
    /// The stamps in pipeline order, with their stage names.
    pub fn ordered(&self) -> [(&'static str, u64); 6] {
        [
            ("capture", self.capture_ns),
            ("frame_published", self.frame_published_ns),
            ("heightmap_published", self.heightmap_published_ns),
            ("qmaps_published", self.qmaps_published_ns),
            ("proposal_received", self.proposal_received_ns),
            ("first_setpoint", self.first_setpoint_ns),
        ]
    }
}

/// Axis-aligned workspace volume in the world frame (m).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceBounds {
    pub x_min_m: f64,
    pub x_max_m: f64,
    pub y_min_m: f64,
    pub y_max_m: f64,
    /// Points below this height (m, world z) are not part of the scene.
    pub z_min_m: f64,
    /// Points above this height (m, world z) are ignored (e.g. the arm).
    pub z_max_m: f64,
}

impl Default for WorkspaceBounds {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why a message was rejected by [`FrameHeader::validate`] or [`HeightmapHeader::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    #[error("{message}: field `{field}` is {found}, expected {expected}")]
    BadField {
        message: &'static str,
        field: &'static str,
        found: String,
        expected: String,
    },
}

fn bad(
    message: &'static str,
    field: &'static str,
    found: impl ToString,
    expected: impl ToString,
) -> MessageError {
    MessageError::BadField {
        message,
        field,
        found: found.to_string(),
        expected: expected.to_string(),
    }
}

/// The two parts of an image payload (frames, heightmaps): `color_len` colour bytes, then f32
/// values from `f32_offset` to the end. The payload's length was validated by its header.
fn color_then_f32<'a>(
    payload: &'a [u8],
    color_len: usize,
    f32_offset: usize,
    message: &'static str,
) -> Result<(&'a [u8], &'a [f32]), MessageError> {
    let values = bytemuck::try_cast_slice(&payload[f32_offset..]).map_err(|e| {
        bad(
            message,
            "payload alignment",
            format!("{e:?}"),
            "f32 values on a 4-byte boundary",
        )
    })?;
    Ok((&payload[..color_len], values))
}

/// The writing side of [`color_then_f32`]: colour bytes, zero padding to 4, `count` f32s.
fn color_then_f32_mut<'a>(
    w: &mut PayloadWriter<'a>,
    color_len: usize,
    count: usize,
) -> Result<(&'a mut [u8], &'a mut [f32]), TransportError> {
    let color = w.bytes(color_len)?;
    w.align(4)?;
    Ok((color, w.f32s(count)?))
}

/// A NUL-padded UTF-8 text of at most 255 bytes (paths and error messages).
#[repr(C)]
#[derive(Clone, Copy, ZeroCopySend)]
pub struct FixedText {
    pub len: u32,
    pub bytes: [u8; 252],
}

impl Default for FixedText {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; 252],
        }
    }
}

impl std::fmt::Debug for FixedText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl FixedText {
    /// Stores `text`, cut at a character boundary if longer than the capacity.
    pub fn new(text: &str) -> Self {
        let mut out = Self::default();
        let mut end = text.len().min(out.bytes.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        out.bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        out.len = end as u32;
        out
    }

    /// The text, or "" if the bytes are not valid UTF-8 (a corrupt message).
    pub fn as_str(&self) -> &str {
        let len = (self.len as usize).min(self.bytes.len());
        std::str::from_utf8(&self.bytes[..len]).unwrap_or("")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_text_round_trips_and_truncates_on_char_boundary() {
        assert_eq!(FixedText::new("scenes/a.toml").as_str(), "scenes/a.toml");
        let long = "é".repeat(200);
        let t = FixedText::new(&long);
        assert!(t.as_str().len() <= 252 && t.as_str().chars().all(|c| c == 'é'));
        let mut corrupt = FixedText::new("ab");
        corrupt.len = 9999;
        assert_eq!(corrupt.as_str().len(), 252.min(corrupt.bytes.len()));
    }
}
