//! The episode as an animated GIF from the camera: one picture per camera frame (half size),
//! each grasp drawn where it was aimed (its closing axis projected through the camera) in the
//! colour of its outcome, each push as its stroke from where it starts (blue), with a strip of
//! that colour along the bottom.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgb, RgbImage, RgbaImage};
use ipc_types::messages::{outcome, FrameHeader};

/// Frames kept at most (a long episode keeps its first ones).
const MAX_FRAMES: usize = 400;
/// How long each picture shows.
const FRAME_DELAY_MS: u32 = 700;
/// Half the jaw opening drawn along the closing axis (m).
const DRAWN_HALF_OPENING_M: f64 = 0.04;
/// Length of a drawn push stroke (m): VPG's 10 cm push.
const DRAWN_PUSH_LENGTH_M: f64 = 0.1;
/// Colour of a push, whatever it changed.
pub const PUSH_COLOUR: [u8; 3] = [50, 120, 240];

/// Colour of an outcome: placed green, held then lost amber, touched only orange,
/// unexecutable grey, missed red.
pub fn outcome_colour(flags: u32) -> [u8; 3] {
    if flags & outcome::PLACED != 0 {
        [40, 200, 70]
    } else if flags & (outcome::HELD | outcome::SLIPPED) != 0 {
        [250, 190, 30]
    } else if flags & outcome::CONTACT != 0 {
        [250, 120, 30]
    } else if flags & outcome::INVALID != 0 {
        [150, 150, 150]
    } else {
        [230, 40, 40]
    }
}

struct Picture {
    image: RgbImage,
    camera_to_world: [f64; 16],
    /// Intrinsics of the half-size picture.
    intrinsics_px: [f64; 4],
}

#[derive(Default)]
pub struct EpisodeGif {
    pictures: BTreeMap<u64, Picture>,
    grasps_marked: usize,
    pushes_marked: usize,
}

impl EpisodeGif {
    /// Keeps a camera frame (RGB8 `width × height`) at half size.
    pub fn add_frame(&mut self, header: &FrameHeader, color: &[u8]) {
        if self.pictures.len() >= MAX_FRAMES {
            return;
        }
        let (w, h) = (header.width / 2, header.height / 2);
        let src_w = header.width as usize;
        let image = RgbImage::from_fn(w, h, |x, y| {
            let mut acc = [0u32; 3];
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let i = 3 * ((2 * y as usize + dy) * src_w + 2 * x as usize + dx);
                for c in 0..3 {
                    acc[c] += color[i + c] as u32;
                }
            }
            Rgb(acc.map(|v| (v / 4) as u8))
        });
        self.pictures.insert(
            header.frame_id,
            Picture {
                image,
                camera_to_world: header.camera_to_world,
                intrinsics_px: [
                    header.fx / 2.0,
                    header.fy / 2.0,
                    header.cx / 2.0,
                    header.cy / 2.0,
                ],
            },
        );
    }

    /// Draws the grasp chosen in frame `frame_id` at world `position_m` with gripper yaw
    /// `yaw_rad`, in the colour of its outcome flags. False when that frame is not kept.
    pub fn mark_grasp(
        &mut self,
        frame_id: u64,
        position_m: [f64; 3],
        yaw_rad: f64,
        flags: u32,
    ) -> bool {
        let (ax, ay) = ipc_types::closing_axis(yaw_rad);
        let half = DRAWN_HALF_OPENING_M;
        let a = [
            position_m[0] - half * ax,
            position_m[1] - half * ay,
            position_m[2],
        ];
        let b = [
            position_m[0] + half * ax,
            position_m[1] + half * ay,
            position_m[2],
        ];
        let marked = self.mark(frame_id, a, b, &[a, b], Rgb(outcome_colour(flags)));
        self.grasps_marked += marked as usize;
        marked
    }

    /// Draws the push chosen in frame `frame_id`: its stroke from world `start_m` along
    /// `direction_rad` (world yaw), a dot where it starts. False when that frame is not kept.
    pub fn mark_push(&mut self, frame_id: u64, start_m: [f64; 3], direction_rad: f64) -> bool {
        let (s, c) = direction_rad.sin_cos();
        let end = [
            start_m[0] + DRAWN_PUSH_LENGTH_M * c,
            start_m[1] + DRAWN_PUSH_LENGTH_M * s,
            start_m[2],
        ];
        let marked = self.mark(frame_id, start_m, end, &[start_m], Rgb(PUSH_COLOUR));
        self.pushes_marked += marked as usize;
        marked
    }

    /// Draws the world segment a–b with dots at `dots` and the bottom strip, in `colour`.
    fn mark(
        &mut self,
        frame_id: u64,
        a: [f64; 3],
        b: [f64; 3],
        dots: &[[f64; 3]],
        colour: Rgb<u8>,
    ) -> bool {
        let Some(p) = self.pictures.get_mut(&frame_id) else {
            return false;
        };
        let project =
            |w: [f64; 3]| ipc_types::world_to_image(&p.camera_to_world, p.intrinsics_px, w);
        if let (Some(a), Some(b)) = (project(a), project(b)) {
            draw_segment(&mut p.image, a, b, colour);
            for d in dots.iter().filter_map(|&d| project(d)) {
                draw_disc(&mut p.image, d, 3.0, colour);
            }
        }
        let (w, h) = (p.image.width(), p.image.height());
        for y in h.saturating_sub(8)..h {
            for x in 0..w {
                p.image.put_pixel(x, y, colour);
            }
        }
        true
    }

    pub fn frames(&self) -> usize {
        self.pictures.len()
    }

    pub fn grasps_marked(&self) -> usize {
        self.grasps_marked
    }

    pub fn pushes_marked(&self) -> usize {
        self.pushes_marked
    }

    /// Writes the animation (looping), in frame order.
    pub fn write(&self, path: &Path) -> Result<()> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut encoder = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
        encoder
            .set_repeat(Repeat::Infinite)
            .with_context(|| format!("cannot write {}", path.display()))?;
        for p in self.pictures.values() {
            let rgba = RgbaImage::from_fn(p.image.width(), p.image.height(), |x, y| {
                let [r, g, b] = p.image.get_pixel(x, y).0;
                image::Rgba([r, g, b, 255])
            });
            let delay = Delay::from_numer_denom_ms(FRAME_DELAY_MS, 1);
            encoder
                .encode_frame(Frame::from_parts(rgba, 0, 0, delay))
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }
}

fn put(img: &mut RgbImage, x: f64, y: f64, colour: Rgb<u8>) {
    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

fn draw_segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 2000);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)] {
            put(img, x + dx, y + dy, colour);
        }
    }
}

fn draw_disc(img: &mut RgbImage, c: (f64, f64), r: f64, colour: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, c.0 + dx as f64, c.1 + dy as f64, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(frame_id: u64) -> FrameHeader {
        FrameHeader {
            frame_id,
            ..crate::viewer::test_camera_header()
        }
    }

    #[test]
    fn a_marked_grasp_and_push_are_drawn_where_the_camera_sees_them_and_the_gif_reads_back() {
        let grey = vec![128u8; 640 * 480 * 3];
        let mut gif = EpisodeGif::default();
        gif.add_frame(&header(3), &grey);
        gif.add_frame(&header(4), &grey);
        assert!(!gif.mark_grasp(99, [0.5, 0.0, 0.0], 0.0, outcome::PLACED));
        assert!(gif.mark_grasp(3, [0.5, 0.0, 0.0], 0.0, outcome::PLACED));
        // The workspace centre is under the optical axis: the picture's centre (160, 120) is
        // on the drawn axis, in the placed colour.
        let p = &gif.pictures[&3].image;
        assert_eq!(p.get_pixel(160, 120).0, outcome_colour(outcome::PLACED));
        assert_eq!(gif.pictures[&4].image.get_pixel(160, 120).0, [128; 3]);
        // A push from the centre towards +x: blue where it starts, grey behind it, and the
        // bottom strip blue.
        assert!(gif.mark_push(4, [0.5, 0.0, 0.0], 0.0));
        let p = &gif.pictures[&4].image;
        assert_eq!(p.get_pixel(160, 120).0, PUSH_COLOUR);
        let ahead = ipc_types::world_to_image(
            &gif.pictures[&4].camera_to_world,
            gif.pictures[&4].intrinsics_px,
            [0.55, 0.0, 0.0],
        )
        .unwrap();
        let behind = (2.0 * 160.0 - ahead.0, 2.0 * 120.0 - ahead.1);
        assert_eq!(p.get_pixel(ahead.0 as u32, ahead.1 as u32).0, PUSH_COLOUR);
        assert_eq!(p.get_pixel(behind.0 as u32, behind.1 as u32).0, [128; 3]);
        assert_eq!(p.get_pixel(5, p.height() - 2).0, PUSH_COLOUR);
        assert_eq!((gif.grasps_marked(), gif.pushes_marked()), (1, 1));
        let dir = std::env::temp_dir().join(format!("qpick-gif-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("episode.gif");
        gif.write(&path).unwrap();
        let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
            std::fs::File::open(&path).unwrap(),
        ))
        .unwrap();
        use image::AnimationDecoder;
        let frames = decoder.into_frames().collect_frames().unwrap();
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[0].buffer().width(), 320);
        std::fs::remove_dir_all(&dir).ok();
    }
}
