//! `qpick plot --session runs/NAME` or `qpick plot --training-log F`: the training curve
//! (grasp success over the last 200 attempts, scaled by i/200 before attempt 200, as the
//! paper's Fig. 3) as a PNG, and the training figures computed from the log.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ipc_types::records::checkpoint::{checkpoint_paths, read_meta};
use ipc_types::records::session::{heightmap_frame_id, HEIGHTMAPS_DIR, LATEST_CHECKPOINT};
use ipc_types::records::training_log::{read_training_csv, training_rows, TrainingRow};
use ipc_types::records::transition::{read_transitions, TRANSITIONS_FILE};
use plotters::prelude::*;

use crate::training_log::{figures, success_curve, CurvePoint, TrainingFigures};
use crate::viewer::qmap_image::{self, DrawnGrasp, DrawnPush};

/// The training rows of a session (from its transitions log, as `training.csv` holds them).
fn session_rows(transitions: &Path) -> Result<Vec<TrainingRow>> {
    Ok(training_rows(&read_transitions(transitions)?))
}

/// `--training-log F`: the figures of a training log and its curve, written beside it as
/// `F` with the extension `.png`.
pub fn plot_training_log(log: &Path) -> Result<(TrainingFigures, PathBuf)> {
    let rows = read_training_csv(log)?;
    if rows.is_empty() {
        bail!("{}: the training log holds no rows", log.display());
    }
    let path = log.with_extension("png");
    draw_curve(&success_curve(&rows), &path)
        .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
    Ok((figures(&rows), path))
}

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers a system font for labels; without one the plot has no text.
fn register_font() -> bool {
    for p in FONT_PATHS {
        if let Ok(bytes) = std::fs::read(p) {
            let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, leaked).is_ok() {
                return true;
            }
        }
    }
    false
}

/// Writes `success.png` into the session's `plots/` and returns its path.
pub fn plot_session(session: &Path) -> Result<Vec<PathBuf>> {
    let transitions = session.join(TRANSITIONS_FILE);
    if !transitions.exists() {
        bail!(
            "{}: no {TRANSITIONS_FILE}: not a training session",
            session.display()
        );
    }
    let curve = success_curve(&session_rows(&transitions)?);
    if curve.is_empty() {
        bail!(
            "{}: the session holds no transitions yet",
            transitions.display()
        );
    }
    let out_dir = session.join("plots");
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let path = out_dir.join("success.png");
    draw_curve(&curve, &path)
        .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
    let mut written = vec![path];
    let checkpoint = session.join(LATEST_CHECKPOINT);
    if checkpoint_paths(&checkpoint).1.exists() {
        let overlay = out_dir.join("qmap_overlay.png");
        written.extend(qmap_overlay(session, &checkpoint, &overlay)?);
    }
    Ok(written)
}

/// The newest heightmap the session persisted (by frame id).
fn newest_heightmap(session: &Path) -> Result<u64> {
    let dir = session.join(HEIGHTMAPS_DIR);
    let newest = std::fs::read_dir(&dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .flatten()
        .filter_map(|e| heightmap_frame_id(&e.file_name().to_string_lossy()))
        .max();
    newest.with_context(|| format!("{}: no heightmaps", dir.display()))
}

/// Runs the session's latest checkpoint on its newest heightmap and writes, per head, the best
/// Q over rotations per cell over the colour heightmap at full resolution (3 pixels per 2 mm
/// cell, +y up) with a labelled colour bar: `out` for the grasp head with its best grasp along
/// the closing axis and, for a push-and-grasp model, `<out>_push.png` for the push head (both
/// directions) with its best push drawn from its start. The label says which of the two the
/// greedy policy takes. Returns the files written.
pub fn qmap_overlay(session: &Path, checkpoint: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let meta = read_meta(checkpoint)?;
    let frame = newest_heightmap(session)?;
    let hm = inference::learner::load_heightmap_png(&session.join(HEIGHTMAPS_DIR), frame)?;
    let model_config = ipc_types::config::ModelConfig {
        backbone: meta.backbone,
        num_rotations: meta.num_rotations as u32,
        rotation_span_deg: meta.rotation_span_deg,
        use_depth: meta.use_depth,
        pad_rotations: meta.pad_rotations,
        push: meta.push,
        ..Default::default()
    };
    let model = inference::QModel::new(&model_config, meta.rows, meta.cols)?;
    let mut opt = inference::optim::SgdMomentum::new(
        Vec::new(),
        inference::optim::SgdParams {
            learning_rate: 0.0,
            momentum: 0.0,
            weight_decay: 0.0,
        },
    );
    inference::checkpoint::load(checkpoint, &model, &mut opt)?;
    let q = model.infer(hm.view())?;
    let (rows, cols) = (hm.rows, hm.cols);
    let span = meta.rotation_span_deg;
    // The drawn push is as long as the default config's push.
    let defaults = ipc_types::config::Config::default();
    let (cell_m, push_length_m) = (defaults.workspace.cell_m, defaults.controller.push_length_m);
    let chosen = q.best().map(|b| b.primitive);
    let best_over = |primitives: std::ops::Range<usize>| -> Vec<f32> {
        let mut best = vec![f32::NEG_INFINITY; rows * cols];
        for p in primitives {
            for map in q.primitive_maps(p).chunks_exact(rows * cols) {
                for (b, v) in best.iter_mut().zip(map) {
                    *b = b.max(*v);
                }
            }
        }
        best
    };
    let grasp = q.best_in(0..1).map(|b| DrawnGrasp {
        row: b.row,
        col: b.col,
        yaw_rad: ipc_types::rotation_to_yaw(b.rotation, q.num_rotations, span),
    });
    // Which head the greedy policy takes, for a model with both.
    let title = |head: &str, is_push: bool| match chosen {
        Some(c) if q.num_primitives > 1 && (c > 0) == is_push => format!("{head}: chosen"),
        _ => head.to_string(),
    };
    let grasp_map = qmap_image::render(&hm.color, &best_over(0..1), rows, cols, grasp, 3);
    write_overlay(grasp_map, &title("grasp", false), out)?;
    let mut written = vec![out.to_path_buf()];
    if q.num_primitives > 1 {
        let push_out = out.with_file_name(format!(
            "{}_push.png",
            out.file_stem()
                .map_or("qmap_overlay".into(), |s| s.to_string_lossy())
        ));
        let mut push_map = qmap_image::render(
            &hm.color,
            &best_over(1..q.num_primitives),
            rows,
            cols,
            None,
            3,
        );
        if let Some(b) = q.best_in(1..q.num_primitives) {
            let yaw = ipc_types::rotation_to_yaw(b.rotation, q.num_rotations, span);
            let push = DrawnPush {
                row: b.row,
                col: b.col,
                direction_rad: ipc_types::messages::primitive::push_direction_rad(
                    b.primitive as u32,
                    yaw,
                ),
                length_cells: push_length_m / cell_m,
            };
            qmap_image::draw_push(&mut push_map.image, push, rows, 3);
        }
        write_overlay(push_map, &title("push", true), &push_out)?;
        written.push(push_out);
    }
    Ok(written)
}

/// Writes an overlay with its colour bar's labels and a title on the right.
fn write_overlay(overlay: qmap_image::Overlay, title: &str, out: &Path) -> Result<()> {
    let (w, h) = (overlay.image.width(), overlay.image.height());
    // Room on the right for the colour bar's labels.
    let label_w = 110;
    let mut canvas = image::RgbImage::from_pixel(w + label_w, h, image::Rgb([255; 3]));
    image::imageops::overlay(&mut canvas, &overlay.image, 0, 0);
    if register_font() {
        let mut buf = canvas.into_raw();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w + label_w, h)).into_drawing_area();
            let style = ("sans-serif", 16).into_font().color(&BLACK);
            let x = w as i32 + 4;
            let draw = |text: String, y: i32| {
                root.draw_text(&text, &style, (x, y))
                    .map_err(|e| anyhow::anyhow!("{e}"))
            };
            draw(format!("{:.3}", overlay.q_max), 2)?;
            draw(format!("{:.3}", overlay.q_min), h as i32 - 20)?;
            draw(title.to_string(), h as i32 / 2 - 36)?;
            draw("best Q over".into(), h as i32 / 2 - 18)?;
            draw("rotations".into(), h as i32 / 2)?;
            root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        canvas = image::RgbImage::from_raw(w + label_w, h, buf)
            .context("overlay buffer has the wrong size")?;
    }
    canvas
        .save(out)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok(())
}

fn draw_curve(curve: &[CurvePoint], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let with_text = register_font();
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let max_it = curve.last().map_or(1, |p| p.iteration.max(1));
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if with_text {
        builder
            .caption("Grasp success (last 200 attempts)", ("sans-serif", 22))
            .x_label_area_size(40)
            .y_label_area_size(50);
    }
    let mut chart = builder.build_cartesian_2d(0u64..max_it, 0f64..1f64)?;
    if with_text {
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc("success rate")
            .draw()?;
    } else {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .draw()?;
    }
    let all = chart.draw_series(LineSeries::new(
        curve.iter().map(|p| (p.iteration, p.success)),
        &BLUE,
    ))?;
    if with_text {
        all.label("all attempts (scaled by i/200 before 200)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    }
    let greedy = chart.draw_series(LineSeries::new(
        curve
            .iter()
            .filter_map(|p| p.greedy_success.map(|g| (p.iteration, g))),
        &RED,
    ))?;
    if with_text {
        greedy
            .label("greedy attempts")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()?;
    }
    root.present()?;
    Ok(())
}
