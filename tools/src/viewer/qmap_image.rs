//! A Q-map people can read: the Q values of one rotation as a heat overlay on the colour
//! heightmap, at the heightmap's full resolution (one pixel per 2 mm cell, optionally scaled
//! up), the chosen grasp drawn along its closing axis, and a colour bar beside it. Images are
//! top-down with +x to the right and +y up (heightmap row 0 is y-min, so rows are flipped).

use image::{Rgb, RgbImage};

/// Width of the colour bar and of the gap before it, in output pixels.
const BAR_WIDTH_PX: u32 = 18;
const BAR_GAP_PX: u32 = 6;

/// Colour of a normalised value: a dark-blue → teal → yellow ramp (viridis-like: ordered in
/// lightness, so the map reads in grey and to colour-blind eyes).
pub fn heat(v: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    } * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let t = x - i as f32;
    std::array::from_fn(|c| (STOPS[i][c] * (1.0 - t) + STOPS[i + 1][c] * t).round() as u8)
}

/// The grasp to draw: heightmap cell and gripper yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnGrasp {
    pub row: usize,
    pub col: usize,
    pub yaw_rad: f64,
}

/// A push to draw: from its start cell along its direction, `length_cells` long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrawnPush {
    pub row: usize,
    pub col: usize,
    pub direction_rad: f64,
    pub length_cells: f64,
}

/// A rendered overlay and the Q range its colour bar spans.
pub struct Overlay {
    pub image: RgbImage,
    pub q_min: f32,
    pub q_max: f32,
    /// Where the map ends and the bar begins (output pixels).
    pub map_width_px: u32,
}

/// Renders `q` (`rows × cols`, row-major, the heightmap's frame) over `color` (RGB8, same
/// shape), each cell `scale × scale` pixels, with a colour bar on the right. Non-finite Q
/// (masked cells) shows the heightmap alone.
pub fn render(
    color: &[u8],
    q: &[f32],
    rows: usize,
    cols: usize,
    grasp: Option<DrawnGrasp>,
    scale: u32,
) -> Overlay {
    let scale = scale.max(1);
    let (q_min, q_max) = q
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let (q_min, q_max) = if q_min.is_finite() {
        (q_min, q_max)
    } else {
        (0.0, 0.0)
    };
    let span = (q_max - q_min).max(1e-6);
    let map_w = cols as u32 * scale;
    let map_h = rows as u32 * scale;
    let mut img = RgbImage::from_pixel(map_w + BAR_GAP_PX + BAR_WIDTH_PX, map_h, Rgb([255; 3]));
    for row in 0..rows {
        for col in 0..cols {
            let i = row * cols + col;
            let base = [color[3 * i], color[3 * i + 1], color[3 * i + 2]];
            let px = if q[i].is_finite() {
                let h = heat((q[i] - q_min) / span);
                std::array::from_fn(|c| (0.45 * base[c] as f32 + 0.55 * h[c] as f32) as u8)
            } else {
                base
            };
            // Flip rows: +y up.
            let y0 = (rows - 1 - row) as u32 * scale;
            for dy in 0..scale {
                for dx in 0..scale {
                    img.put_pixel(col as u32 * scale + dx, y0 + dy, Rgb(px));
                }
            }
        }
    }
    for y in 0..map_h {
        let v = 1.0 - y as f32 / (map_h.max(2) - 1) as f32;
        for x in 0..BAR_WIDTH_PX {
            img.put_pixel(map_w + BAR_GAP_PX + x, y, Rgb(heat(v)));
        }
    }
    if let Some(g) = grasp {
        draw_grasp(&mut img, g, rows, scale);
    }
    Overlay {
        image: img,
        q_min,
        q_max,
        map_width_px: map_w,
    }
}

/// Draws a push onto an overlay of a `rows`-row map at `scale`: a white line from the start
/// along the direction with a black head at the end (where the closed fingers stop).
pub fn draw_push(img: &mut RgbImage, p: DrawnPush, rows: usize, scale: u32) {
    let (dx, dy) = (p.direction_rad.cos(), p.direction_rad.sin());
    let start_x = (p.col as f64 + 0.5) * scale as f64;
    let start_y = (rows as f64 - p.row as f64 - 0.5) * scale as f64;
    let len = p.length_cells * scale as f64;
    let steps = (2.0 * len) as i64;
    for k in 0..=steps {
        let t = k as f64 / 2.0;
        // Image y grows downwards while world y grows upwards.
        let (x, y) = (start_x + t * dx, start_y - t * dy);
        let head = t > len - 4.0 * scale as f64;
        let colour = if head {
            Rgb([0, 0, 0])
        } else {
            Rgb([255, 255, 255])
        };
        let w = if head { 3i64 } else { 1 };
        for a in -w..=w {
            for b in -w..=w {
                let (px, py) = (x as i64 + a, y as i64 + b);
                if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                    img.put_pixel(px as u32, py as u32, colour);
                }
            }
        }
    }
}

/// The closing axis as a white line with black ends (the finger positions), 30 cells long.
fn draw_grasp(img: &mut RgbImage, g: DrawnGrasp, rows: usize, scale: u32) {
    let (dx, dy) = ipc_types::closing_axis(g.yaw_rad);
    let centre_x = (g.col as f64 + 0.5) * scale as f64;
    let centre_y = (rows as f64 - g.row as f64 - 0.5) * scale as f64;
    let half = 15.0 * scale as f64;
    let steps = (2.0 * half) as i64;
    for k in -steps..=steps {
        let t = k as f64 / 2.0;
        // Image y grows downwards while world y grows upwards.
        let x = centre_x + t * dx;
        let y = centre_y - t * dy;
        let colour = if t.abs() > half - 2.0 * scale as f64 {
            Rgb([0, 0, 0])
        } else {
            Rgb([255, 255, 255])
        };
        for w in -1i64..=1 {
            let (px, py) = (x as i64 + w * (dy.abs() > 0.5) as i64, y as i64 + w);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_push_is_drawn_from_its_start_along_its_direction() {
        let (rows, cols) = (40, 40);
        let mut o = render(
            &vec![0u8; rows * cols * 3],
            &vec![0.5; rows * cols],
            rows,
            cols,
            None,
            2,
        );
        let before = o.image.clone();
        // From cell (row 20, col 5) along +x, 20 cells: pixels change to the right, not left.
        draw_push(
            &mut o.image,
            DrawnPush {
                row: 20,
                col: 5,
                direction_rad: 0.0,
                length_cells: 20.0,
            },
            rows,
            2,
        );
        let y = ((rows - 20) as u32) * 2 - 1;
        let changed = |x: u32| o.image.get_pixel(x, y) != before.get_pixel(x, y);
        assert!(changed(11) && changed(30) && changed(50), "along the push");
        assert!(!changed(4), "nothing behind the start");
        assert_eq!(
            *o.image.get_pixel(50, y),
            Rgb([0, 0, 0]),
            "the head at the end"
        );
    }

    #[test]
    fn heat_runs_dark_to_light() {
        let lum = |c: [u8; 3]| 0.3 * c[0] as f32 + 0.59 * c[1] as f32 + 0.11 * c[2] as f32;
        let mut last = -1.0;
        for i in 0..=20 {
            let l = lum(heat(i as f32 / 20.0));
            assert!(l > last, "lightness must rise: {i} {l} after {last}");
            last = l;
        }
        assert_eq!(heat(f32::NAN), heat(0.0));
        assert_eq!(heat(7.0), heat(1.0));
    }

    #[test]
    fn overlay_has_full_resolution_a_bar_and_the_grasp() {
        let (rows, cols) = (20, 30);
        let color = vec![100u8; rows * cols * 3];
        let mut q: Vec<f32> = (0..rows * cols).map(|i| i as f32 / 600.0).collect();
        q[0] = f32::NEG_INFINITY;
        let g = DrawnGrasp {
            row: 10,
            col: 15,
            yaw_rad: 0.0,
        };
        let o = render(&color, &q, rows, cols, Some(g), 3);
        assert_eq!(o.map_width_px, 90);
        assert_eq!(o.image.height(), 60);
        assert_eq!(o.image.width(), 90 + BAR_GAP_PX + BAR_WIDTH_PX);
        assert_eq!(o.q_min, q[1]);
        assert_eq!(o.q_max, q[rows * cols - 1]);
        // The masked cell (row 0 = bottom of the picture) shows the heightmap alone.
        assert_eq!(o.image.get_pixel(0, 59).0, [100, 100, 100]);
        // The bar: highest Q at the top.
        let bar_x = 90 + BAR_GAP_PX + 2;
        assert_eq!(o.image.get_pixel(bar_x, 0).0, heat(1.0));
        assert_eq!(o.image.get_pixel(bar_x, 59).0, heat(0.0));
        // The grasp centre (row 10 → picture row 9 from the top, in 3-pixel cells) is white.
        let (cx, cy) = (15 * 3 + 1, (20 - 10 - 1) * 3 + 1);
        assert_eq!(o.image.get_pixel(cx, cy).0, [255, 255, 255]);
        // Along x (yaw 0 closes along x): white a few cells away, still on the same row.
        assert_eq!(o.image.get_pixel(cx + 15, cy).0, [255, 255, 255]);
    }
}
