//! RGB-D frame → colour and depth heightmaps over the workspace (VPG's projection).
//!
//! Every valid depth pixel is back-projected with the frame's pinhole intrinsics, moved into
//! the world by the frame's camera-to-world pose, kept if it lies inside the workspace volume,
//! and binned by (x, y) into cells of `cell_m`: row = ⌊(y − y_min)/cell⌋, column =
//! ⌊(x − x_min)/cell⌋ (`ipc_types::conventions`). The highest point of a cell wins and brings
//! its colour. Depth heightmap = z − table height (the table top is z = 0), negatives → 0;
//! empty cells are 0 in both maps. Depth pixels that are 0, NaN or ±∞ are no return.

use ipc_types::conventions::{image_to_world, world_to_pixel};
use ipc_types::messages::{FrameHeader, FrameLayout, MessageError, WorkspaceBounds};

/// Height of the table top in the world (m).
pub const TABLE_Z_M: f64 = 0.0;

/// Colour (RGB8) and depth (f32 m above the table) heightmaps, row-major, row 0 at `y_min`:
/// the contract's owned heightmap.
pub use ipc_types::messages::HeightmapImage as Heightmap;

fn grid_size(ws: &WorkspaceBounds, cell_m: f64) -> Result<(usize, usize), MessageError> {
    let bad = |found: String| MessageError::BadField {
        message: "heightmap",
        field: "workspace / cell_m",
        found,
        expected: "a workspace of 1..=4096 cells of a finite size > 0 each way".into(),
    };
    if !(cell_m.is_finite() && cell_m > 0.0) {
        return Err(bad(format!("cell_m = {cell_m}")));
    }
    let (rows, cols) = (ws.rows(cell_m), ws.cols(cell_m));
    if rows == 0 || cols == 0 || rows > 4096 || cols > 4096 {
        return Err(bad(format!("{rows}×{cols} cells")));
    }
    Ok((rows, cols))
}

/// Reusable projection state: the per-cell z-buffer and winning pixel (no allocation per frame).
#[derive(Debug, Default)]
pub struct Projector {
    best_z: Vec<f32>,
    best_pixel: Vec<u32>,
    /// The grid of the last [`Projector::scan`].
    rows: usize,
    cols: usize,
}

const NO_PIXEL: u32 = u32::MAX;

impl Projector {
    pub fn new() -> Self {
        Self::default()
    }

    /// Projects a frame into `out` (resized to the workspace grid): [`Projector::scan`] then
    /// [`Projector::write_cells`].
    pub fn project_into(
        &mut self,
        header: &FrameHeader,
        payload: &[u8],
        ws: &WorkspaceBounds,
        cell_m: f64,
        out: &mut Heightmap,
    ) -> Result<(), MessageError> {
        let (rows, cols) = self.scan(header, payload, ws, cell_m)?;
        out.rows = rows;
        out.cols = cols;
        out.color.clear();
        out.color.resize(rows * cols * 3, 0);
        out.depth.clear();
        out.depth.resize(rows * cols, 0.0);
        let layout = FrameLayout::new(header.width as usize, header.height as usize);
        self.write_cells(
            &payload[..layout.color_len()],
            &mut out.color,
            &mut out.depth,
        );
        Ok(())
    }

    /// Pass 1: finds each cell's highest point in the frame; returns the grid (rows, cols).
    /// Fast path: the world ray of pixel (u, v) is `R·((u − cx)/fx, (v − cy)/fy, 1)`, affine in
    /// u, so each point costs a few multiply-adds in f32.
    pub fn scan(
        &mut self,
        header: &FrameHeader,
        payload: &[u8],
        ws: &WorkspaceBounds,
        cell_m: f64,
    ) -> Result<(usize, usize), MessageError> {
        let layout = header.validate(payload.len())?;
        let (rows, cols) = grid_size(ws, cell_m)?;
        let cells = rows * cols;
        self.best_z.clear();
        self.best_z.resize(cells, f32::NEG_INFINITY);
        self.best_pixel.clear();
        self.best_pixel.resize(cells, NO_PIXEL);

        let m = &header.camera_to_world;
        let (w, h) = (layout.width, layout.height);
        let depth_bytes = &payload[layout.depth_offset..layout.total_len];
        // Rotation columns scaled by the intrinsics, in f64 then f32 for the loop. Coordinates
        // are taken relative to the workspace corner so f32 keeps sub-µm precision.
        let col_step = [m[0] / header.fx, m[4] / header.fx, m[8] / header.fx];
        let inv_cell = 1.0 / cell_m;
        let (x0, y0) = (ws.x_min_m, ws.y_min_m);
        let t = [
            ((m[3] - x0) * inv_cell) as f32,
            ((m[7] - y0) * inv_cell) as f32,
            m[11] as f32,
        ];
        let su = [
            (col_step[0] * inv_cell) as f32,
            (col_step[1] * inv_cell) as f32,
            col_step[2] as f32,
        ];
        let (zmin, zmax) = (ws.z_min_m as f32, ws.z_max_m as f32);
        let (rows_f, cols_f) = (rows as f32, cols as f32);
        for v in 0..h {
            let yv = (v as f64 - header.cy) / header.fy;
            let ray0 = [
                m[0] * (-header.cx / header.fx) + m[1] * yv + m[2],
                m[4] * (-header.cx / header.fx) + m[5] * yv + m[6],
                m[8] * (-header.cx / header.fx) + m[9] * yv + m[10],
            ];
            let r0 = [
                (ray0[0] * inv_cell) as f32,
                (ray0[1] * inv_cell) as f32,
                ray0[2] as f32,
            ];
            let row_bytes = &depth_bytes[v * w * 4..(v + 1) * w * 4];
            for (u, d4) in row_bytes.chunks_exact(4).enumerate() {
                let d = f32::from_ne_bytes([d4[0], d4[1], d4[2], d4[3]]);
                // Rejects 0, negatives, NaN and ±∞ in one comparison pair.
                if !(d > 0.0 && d < f32::INFINITY) {
                    continue;
                }
                let uf = u as f32;
                let z = t[2] + d * (r0[2] + uf * su[2]);
                let cx = t[0] + d * (r0[0] + uf * su[0]);
                let cy = t[1] + d * (r0[1] + uf * su[1]);
                if !(z >= zmin && z <= zmax && cx >= 0.0 && cx < cols_f && cy >= 0.0 && cy < rows_f)
                {
                    continue;
                }
                let cell = cy as usize * cols + cx as usize;
                if z > self.best_z[cell] {
                    self.best_z[cell] = z;
                    self.best_pixel[cell] = (v * w + u) as u32;
                }
            }
        }
        (self.rows, self.cols) = (rows, cols);
        Ok((rows, cols))
    }

    /// Pass 2: writes the last scan's cells into `color` (RGB8) and `depth` (m above the
    /// table), which may be a loaned heightmap message. `frame_color` is the scanned frame's
    /// colour part; `color`/`depth` hold `rows·cols·3` / `rows·cols` elements.
    pub fn write_cells(&self, frame_color: &[u8], color: &mut [u8], depth: &mut [f32]) {
        let cells = self.rows * self.cols;
        for cell in 0..cells.min(depth.len()) {
            let p = self.best_pixel[cell];
            if p == NO_PIXEL {
                color[cell * 3..cell * 3 + 3].fill(0);
                depth[cell] = 0.0;
                continue;
            }
            let p = p as usize * 3;
            color[cell * 3..cell * 3 + 3].copy_from_slice(&frame_color[p..p + 3]);
            depth[cell] = (self.best_z[cell] - TABLE_Z_M as f32).max(0.0);
        }
    }
}

/// Projects one RGB-D frame into heightmaps over `ws` with cells of `cell_m` (see the module
/// docs). Fails, naming the field, when the header does not match the payload.
pub fn project(
    header: &FrameHeader,
    payload: &[u8],
    ws: &WorkspaceBounds,
    cell_m: f64,
) -> Result<Heightmap, MessageError> {
    let mut out = Heightmap::zeros(0, 0);
    Projector::new().project_into(header, payload, ws, cell_m, &mut out)?;
    Ok(out)
}

/// The reference projection, point by point in f64 through `ipc_types::conventions`
/// (a point cloud first, then binning, as VPG does). Kept for the benchmark and for tests.
pub fn project_naive(
    header: &FrameHeader,
    payload: &[u8],
    ws: &WorkspaceBounds,
    cell_m: f64,
) -> Result<Heightmap, MessageError> {
    let layout = header.validate(payload.len())?;
    let (rows, cols) = grid_size(ws, cell_m)?;
    let depth_bytes = &payload[layout.depth_offset..layout.total_len];
    let mut points: Vec<([f64; 3], usize)> = Vec::new();
    for v in 0..layout.height {
        for u in 0..layout.width {
            let i = v * layout.width + u;
            let b = &depth_bytes[i * 4..i * 4 + 4];
            let d = f32::from_ne_bytes([b[0], b[1], b[2], b[3]]) as f64;
            if !d.is_finite() || d <= 0.0 {
                continue;
            }
            let intrinsics = [header.fx, header.fy, header.cx, header.cy];
            let p = image_to_world(&header.camera_to_world, intrinsics, u as f64, v as f64, d);
            points.push((p, i));
        }
    }
    let mut out = Heightmap::zeros(rows, cols);
    let mut best = vec![f64::NEG_INFINITY; rows * cols];
    for (p, i) in points {
        if p[2] < ws.z_min_m || p[2] > ws.z_max_m {
            continue;
        }
        let Some((row, col)) = world_to_pixel(ws, cell_m, p[0], p[1]) else {
            continue;
        };
        let cell = row * cols + col;
        if p[2] > best[cell] {
            best[cell] = p[2];
            out.depth[cell] = (p[2] - TABLE_Z_M).max(0.0) as f32;
            out.color[cell * 3..cell * 3 + 3].copy_from_slice(&payload[i * 3..i * 3 + 3]);
        }
    }
    Ok(out)
}
