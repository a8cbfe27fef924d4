//! Colour + 16-bit depth PNG pairs, the image half of two formats: the learner's session
//! heightmaps ([`super::session::heightmap_paths`], depth in [`super::session::DEPTH_PNG_UNIT_M`])
//! and the camera recordings that `qpick record-frames` writes and the replay driver reads
//! (depth in the recording's `depth_scale_m`). Each caller converts depth to and from its own
//! unit; the files themselves are read and written here.

use std::path::Path;

use super::RecordError;

/// An RGB8 image and a 16-bit depth image of the same size, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorDepth {
    pub width: u32,
    pub height: u32,
    /// `width × height × 3` bytes.
    pub color: Vec<u8>,
    /// `width × height` levels, in the format's depth unit.
    pub depth: Vec<u16>,
}

fn image_error(path: &Path, message: String) -> RecordError {
    RecordError::Image {
        path: path.to_path_buf(),
        message,
    }
}

/// Writes the pair as an RGB8 PNG and a 16-bit greyscale PNG.
pub fn write_color_depth(
    color_path: &Path,
    depth_path: &Path,
    pair: &ColorDepth,
) -> Result<(), RecordError> {
    let (w, h) = (pair.width, pair.height);
    let color = image::RgbImage::from_raw(w, h, pair.color.clone()).ok_or_else(|| {
        image_error(
            color_path,
            format!(
                "{} colour bytes are not a {w}×{h} RGB8 image",
                pair.color.len()
            ),
        )
    })?;
    let depth =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, pair.depth.clone())
            .ok_or_else(|| {
                image_error(
                    depth_path,
                    format!("{} depth levels are not a {w}×{h} image", pair.depth.len()),
                )
            })?;
    color
        .save(color_path)
        .map_err(|e| image_error(color_path, format!("cannot write: {e}")))?;
    depth
        .save(depth_path)
        .map_err(|e| image_error(depth_path, format!("cannot write: {e}")))?;
    Ok(())
}

/// Reads a pair written by [`write_color_depth`]; the two images must be the same size.
pub fn read_color_depth(color_path: &Path, depth_path: &Path) -> Result<ColorDepth, RecordError> {
    let open = |p: &Path| image::open(p).map_err(|e| image_error(p, format!("cannot decode: {e}")));
    let color = open(color_path)?.to_rgb8();
    let depth = open(depth_path)?.to_luma16();
    if color.dimensions() != depth.dimensions() {
        return Err(image_error(
            depth_path,
            format!(
                "depth is {:?}, its colour image {} is {:?}",
                depth.dimensions(),
                color_path.display(),
                color.dimensions()
            ),
        ));
    }
    let (width, height) = color.dimensions();
    Ok(ColorDepth {
        width,
        height,
        color: color.into_raw(),
        depth: depth.into_raw(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::test_dir::TestDir;

    #[test]
    fn a_pair_round_trips_and_mismatched_sizes_are_named() {
        let dir = TestDir::new("png");
        let (c, d) = (dir.0.join("a.color.png"), dir.0.join("a.depth.png"));
        let pair = ColorDepth {
            width: 3,
            height: 2,
            color: (0..18).collect(),
            depth: vec![0, 1, 65535, 300, 7, 9],
        };
        write_color_depth(&c, &d, &pair).unwrap();
        assert_eq!(read_color_depth(&c, &d).unwrap(), pair);
        let small = ColorDepth {
            width: 1,
            height: 1,
            color: vec![1, 2, 3],
            depth: vec![4],
        };
        let other = dir.0.join("b.depth.png");
        write_color_depth(&dir.0.join("b.color.png"), &other, &small).unwrap();
        let e = read_color_depth(&c, &other).unwrap_err().to_string();
        assert!(
            e.contains("b.depth.png") && e.contains("a.color.png"),
            "{e}"
        );
        let bad = ColorDepth { width: 4, ..pair };
        let e = write_color_depth(&c, &d, &bad).unwrap_err().to_string();
        assert!(e.contains("not a 4×2 RGB8 image"), "{e}");
    }
}
