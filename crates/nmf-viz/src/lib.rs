//! Pictures of Neural Motion Fields (`nmf`) runs: the reaching error curves (mean with
//! the 25–75 % band) as PNG. Text uses the bundled DejaVu Sans (see
//! `assets/DejaVuSans-LICENSE`), so no system fonts are needed.

use std::path::Path;
use std::sync::Once;

use nmf_sim::Curve;
use plotters::prelude::*;
use plotters::style::FontStyle;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {message}")]
    Plot { path: String, message: String },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; registering it cannot fail but for a bad file.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a plot: its legend label and its curve.
pub struct Series<'a> {
    pub label: &'a str,
    pub curve: &'a Curve,
}

const COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

/// Writes a PNG of two panels side by side — translation error (m) and rotation error
/// (degrees) over time (s), each series' mean with its 25–75 % band — to `path`,
/// through a temporary file renamed when complete.
pub fn reach_curves(
    path: &Path,
    title: &str,
    dt: f64,
    translation: &[Series],
    rotation: &[Series],
) -> Result<()> {
    register_font();
    let err = |e: &dyn std::fmt::Display| Error::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp.png");
    let tmp = path.with_file_name(name);
    {
        let root = BitMapBackend::new(&tmp, (1400, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let root = root
            .titled(title, ("sans-serif", 26))
            .map_err(|e| err(&e))?;
        let panels = root.split_evenly((1, 2));
        for (area, (series, unit)) in panels.iter().zip([
            (translation, "translation error (m)"),
            (rotation, "rotation error (deg)"),
        ]) {
            panel(area, series, unit, dt).map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(&e))
}

fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    series: &[Series],
    unit: &str,
    dt: f64,
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let steps = series.iter().map(|s| s.curve.mean.len()).max().unwrap_or(0);
    let t_max = (steps.max(1) as f64) * dt;
    let y_max = series
        .iter()
        .flat_map(|s| s.curve.p75.iter().chain(&s.curve.mean))
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-6)
        * 1.05;
    let mut chart = ChartBuilder::on(area)
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(unit)
        .label_style(("sans-serif", 16))
        .draw()?;
    for (k, s) in series.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let c = s.curve;
        let band: Vec<(f64, f64)> = c
            .p75
            .iter()
            .enumerate()
            .map(|(i, v)| ((i + 1) as f64 * dt, *v))
            .chain(
                c.p25
                    .iter()
                    .enumerate()
                    .rev()
                    .map(|(i, v)| ((i + 1) as f64 * dt, *v)),
            )
            .filter(|p| p.1.is_finite())
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(
            band,
            colour.mix(0.18).filled(),
        )))?;
        chart
            .draw_series(LineSeries::new(
                c.mean
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(i, v)| ((i + 1) as f64 * dt, *v)),
                colour.stroke_width(2),
            ))?
            .label(s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let curve = Curve {
            mean: vec![0.3, 0.2, 0.1, 0.05],
            median: vec![0.3, 0.2, 0.1, 0.05],
            p25: vec![0.25, 0.15, 0.08, 0.03],
            p75: vec![0.35, 0.25, 0.12, 0.07],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.png");
        let s = [Series {
            label: "learned",
            curve: &curve,
        }];
        reach_curves(&path, "box_a static", 0.02, &s, &s).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert!(bytes.len() > 5_000);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
