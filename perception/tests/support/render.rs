//! A tiny analytic RGB-D renderer for tests and benches: a pinhole camera at any pose looking
//! at the table plane z = 0 and one yawed box standing on it, by exact ray–plane and ray–box
//! (slab) intersection.

#![allow(dead_code)]

use ipc_types::conventions::look_at;
use ipc_types::messages::{FrameHeader, FrameLayout, COLOR_ENCODING_RGB8, DEPTH_ENCODING_F32_M};

pub const TABLE_RGB: [u8; 3] = [90, 90, 90];
pub const BOX_RGB: [u8; 3] = [200, 30, 30];

#[derive(Debug, Clone, Copy)]
pub struct BoxShape {
    /// Centre of the footprint (m).
    pub center: [f64; 2],
    /// Full size along the box's own x, y and z (m).
    pub size: [f64; 3],
    /// Yaw about world z (rad).
    pub yaw: f64,
}

impl BoxShape {
    /// Whether world (x, y) is inside the footprint grown by `margin` (negative shrinks).
    pub fn footprint_contains(&self, x: f64, y: f64, margin: f64) -> bool {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (x - self.center[0], y - self.center[1]);
        let lx = c * dx + s * dy;
        let ly = -s * dx + c * dy;
        lx.abs() <= self.size[0] / 2.0 + margin && ly.abs() <= self.size[1] / 2.0 + margin
    }

    /// Ray parameter of the first hit, by the slab method in the box frame.
    fn hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<f64> {
        let (s, c) = self.yaw.sin_cos();
        let (ox, oy) = (o[0] - self.center[0], o[1] - self.center[1]);
        let lo = [c * ox + s * oy, -s * ox + c * oy, o[2]];
        let ld = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
        let lo_b = [-self.size[0] / 2.0, -self.size[1] / 2.0, 0.0];
        let hi_b = [self.size[0] / 2.0, self.size[1] / 2.0, self.size[2]];
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            if ld[k].abs() < 1e-15 {
                if lo[k] < lo_b[k] || lo[k] > hi_b[k] {
                    return None;
                }
                continue;
            }
            let a = (lo_b[k] - lo[k]) / ld[k];
            let b = (hi_b[k] - lo[k]) / ld[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        (t0 <= t1 && t0 > 0.0).then_some(t0)
    }
}

/// A frame header for a camera at `eye` looking at `target` (image top toward `up`).
pub fn header(
    eye: [f64; 3],
    target: [f64; 3],
    up: [f64; 3],
    w: u32,
    h: u32,
    f: f64,
) -> FrameHeader {
    FrameHeader {
        frame_id: 1,
        trigger_id: 1,
        fx: f,
        fy: f,
        cx: w as f64 / 2.0 - 0.5,
        cy: h as f64 / 2.0 - 0.5,
        camera_to_world: look_at(eye, target, up),
        width: w,
        height: h,
        color_encoding: COLOR_ENCODING_RGB8,
        depth_encoding: DEPTH_ENCODING_F32_M,
        ..Default::default()
    }
}

/// Renders the table and the boxes into a payload laid out by `FrameLayout`.
pub fn render(h: &FrameHeader, boxes: &[BoxShape]) -> Vec<u8> {
    let layout = FrameLayout::new(h.width as usize, h.height as usize);
    let mut out = vec![0u8; layout.total_len];
    let m = &h.camera_to_world;
    let eye = [m[3], m[7], m[11]];
    for v in 0..layout.height {
        for u in 0..layout.width {
            let dc = [(u as f64 - h.cx) / h.fx, (v as f64 - h.cy) / h.fy, 1.0];
            let dw = [
                m[0] * dc[0] + m[1] * dc[1] + m[2] * dc[2],
                m[4] * dc[0] + m[5] * dc[1] + m[6] * dc[2],
                m[8] * dc[0] + m[9] * dc[1] + m[10] * dc[2],
            ];
            let mut best: Option<(f64, [u8; 3])> = None;
            if dw[2] < 0.0 {
                best = Some((-eye[2] / dw[2], TABLE_RGB));
            }
            for b in boxes {
                if let Some(t) = b.hit(eye, dw) {
                    if best.is_none_or(|(bt, _)| t < bt) {
                        best = Some((t, BOX_RGB));
                    }
                }
            }
            let i = v * layout.width + u;
            // With dc.z = 1 the ray parameter is the optical-axis depth.
            let (depth, rgb) = best.map_or((0.0f32, [0; 3]), |(t, c)| (t as f32, c));
            out[i * 3..i * 3 + 3].copy_from_slice(&rgb);
            let at = layout.depth_offset + i * 4;
            out[at..at + 4].copy_from_slice(&depth.to_ne_bytes());
        }
    }
    out
}

/// The standard test scene: a tilted 640 × 480 camera and one yawed box.
pub fn tilted_scene() -> (FrameHeader, Vec<u8>, BoxShape) {
    let b = BoxShape {
        center: [0.52, 0.03],
        size: [0.06, 0.035, 0.045],
        yaw: 0.4,
    };
    let h = header(
        [0.27, -0.17, 0.55],
        [0.5, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        640,
        480,
        450.0,
    );
    let payload = render(&h, &[b]);
    (h, payload, b)
}
