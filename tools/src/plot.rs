//! `qpick plot --session runs/NAME`: the training curve (grasp success over the last 200
//! attempts, scaled by i/200 before attempt 200, as the paper's Fig. 3) as a PNG.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use controller::episode::read_records;
use plotters::prelude::*;

use crate::train::Rolling;

/// One point of the curve per transition.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub iteration: u64,
    pub success: f64,
    pub greedy_success: Option<f64>,
}

/// The rolling curves of a transitions log.
pub fn success_curve(transitions: &Path) -> Result<Vec<CurvePoint>> {
    let records = read_records(transitions)?;
    let mut rolling = Rolling::new(200);
    Ok(records
        .iter()
        .map(|r| {
            rolling.push(r);
            CurvePoint {
                iteration: r.iteration,
                success: rolling.success(),
                greedy_success: rolling.greedy_rate(),
            }
        })
        .collect())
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
    let transitions = session.join("transitions.jsonl");
    if !transitions.exists() {
        bail!("{}: no transitions.jsonl: not a training session", session.display());
    }
    let curve = success_curve(&transitions)?;
    if curve.is_empty() {
        bail!("{}: the session holds no transitions yet", transitions.display());
    }
    let out_dir = session.join("plots");
    std::fs::create_dir_all(&out_dir).with_context(|| format!("cannot create {}", out_dir.display()))?;
    let path = out_dir.join("success.png");
    draw_curve(&curve, &path).map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
    Ok(vec![path])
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
        chart.configure_mesh().disable_x_mesh().disable_y_mesh().draw()?;
    }
    let all = chart.draw_series(LineSeries::new(curve.iter().map(|p| (p.iteration, p.success)), &BLUE))?;
    if with_text {
        all.label("all attempts (scaled by i/200 before 200)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    }
    let greedy = chart.draw_series(LineSeries::new(
        curve.iter().filter_map(|p| p.greedy_success.map(|g| (p.iteration, g))),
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
