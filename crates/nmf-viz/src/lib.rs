//! Pictures of Neural Motion Fields (`nmf`) runs as PNG: the reaching error curves (mean
//! with the 25–75 % band) and cost maps of the learned path length. Text uses the bundled DejaVu Sans (see
//! `assets/DejaVuSans-LICENSE`), so no system fonts are needed.

#[cfg(feature = "rerun")]
pub mod recording;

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
    write_png(path, (1400, 560), |root| {
        let root = root.titled(title, ("sans-serif", 26))?;
        let panels = root.split_evenly((1, 2));
        for (area, (series, unit)) in panels.iter().zip([
            (translation, "translation error (m)"),
            (rotation, "rotation error (deg)"),
        ]) {
            panel(area, series, unit, dt)?;
        }
        Ok(())
    })
}

/// One line of a [`line_panels`] plot.
pub struct Line {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// One panel of a [`line_panels`] plot.
pub struct Panel {
    pub y_label: String,
    pub lines: Vec<Line>,
}

/// Writes a PNG of panels side by side, each with labelled lines over a shared x axis
/// (the training curves: losses and metrics per epoch).
pub fn line_panels(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<()> {
    write_png(path, (700 * panels.len().max(1) as u32, 560), |root| {
        let root = root.titled(title, ("sans-serif", 26))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, p) in areas.iter().zip(panels) {
            let all = || {
                p.lines
                    .iter()
                    .flat_map(|l| &l.points)
                    .filter(|q| q.0.is_finite() && q.1.is_finite())
            };
            let x0 = all().map(|q| q.0).fold(f64::INFINITY, f64::min);
            let x1 = all().map(|q| q.0).fold(f64::NEG_INFINITY, f64::max);
            let y1 = all().map(|q| q.1).fold(0.0f64, f64::max).max(1e-6) * 1.05;
            let (x0, x1) = if x0 < x1 {
                (x0, x1)
            } else {
                (0.0, x0.max(0.0) + 1.0)
            };
            let mut chart = ChartBuilder::on(area)
                .margin(16)
                .x_label_area_size(44)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, 0.0..y1)?;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(p.y_label.as_str())
                .label_style(("sans-serif", 16))
                .draw()?;
            for (k, l) in p.lines.iter().enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                chart
                    .draw_series(LineSeries::new(
                        l.points.iter().copied(),
                        colour.stroke_width(2),
                    ))?
                    .label(l.label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
                chart.draw_series(l.points.iter().map(|&q| Circle::new(q, 3, colour.filled())))?;
            }
            legend(&mut chart)?;
        }
        Ok(())
    })
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The series' legend box, the same on every plot.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Drawn {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()?;
    Ok(())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type Drawn = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws a `size` picture on white with `draw` and writes it to `path` as PNG, through a
/// temporary file renamed when complete.
fn write_png(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area) -> Drawn) -> Result<()> {
    register_font();
    let err = |e: &dyn std::fmt::Display| Error::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp.png");
    let tmp = path.with_file_name(name);
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        if let Err(e) = draw(&root) {
            drop(root);
            let _ = std::fs::remove_file(&tmp);
            return Err(err(&e));
        }
        root.present().map_err(|e| err(&e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| err(&e))
}

/// A cost map (paper Fig. 3): predicted path length on a grid of TCP positions in the
/// table plane, the orientation held at one grasp's.
pub struct CostMap<'a> {
    /// World x and y ranges of the grid (m); `nx` × `ny` cells.
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub nx: usize,
    pub ny: usize,
    /// Path length (m) of each cell, row-major with x fastest.
    pub path_length: &'a [f64],
    /// Cells the collision field judges colliding (p̂ ≥ τ), drawn darkened.
    pub collision: &'a [bool],
    /// The object's outline seen from above (a closed polygon, world x, y).
    pub outline: &'a [(f64, f64)],
    /// The grasp's TCP and its closing direction (unit, x–y).
    pub grasp: (f64, f64),
    pub closing: (f64, f64),
}

/// Green (short) through yellow to red (long) for `t` in [0, 1].
fn traffic(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let (r, g) = if t < 0.5 {
        (2.0 * t, 1.0)
    } else {
        (1.0, 2.0 * (1.0 - t))
    };
    RGBColor((40.0 + 215.0 * r) as u8, (40.0 + 175.0 * g) as u8, 40)
}

/// Writes a cost map as PNG: the cells coloured by path length (green short, red long,
/// scaled to the map's range), darkened where the collision field says colliding, the
/// object's outline, the grasp's TCP and closing line, and a colour bar in metres.
pub fn cost_map(path: &Path, title: &str, map: &CostMap) -> Result<()> {
    let cells = map.nx * map.ny;
    if cells == 0 || map.path_length.len() != cells || map.collision.len() != cells {
        return Err(Error::Plot {
            path: path.display().to_string(),
            message: format!(
                "a {} × {} map needs {cells} values and flags (has {} and {})",
                map.nx,
                map.ny,
                map.path_length.len(),
                map.collision.len()
            ),
        });
    }
    let finite = || map.path_length.iter().copied().filter(|v| v.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo < hi {
        (lo, hi)
    } else {
        (0.0, lo.max(0.0) + 1e-6)
    };
    let scale = move |v: f64| (v - lo) / (hi - lo);
    write_png(path, (900, 760), |root| {
        let root = root.titled(title, ("sans-serif", 22))?;
        let (plot, bar) = root.split_horizontally(760);
        let mut chart = ChartBuilder::on(&plot)
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(map.x[0]..map.x[1], map.y[0]..map.y[1])?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(("sans-serif", 16))
            .draw()?;
        let (dx, dy) = (
            (map.x[1] - map.x[0]) / map.nx as f64,
            (map.y[1] - map.y[0]) / map.ny as f64,
        );
        chart.draw_series((0..cells).map(|k| {
            let (i, j) = (k % map.nx, k / map.nx);
            let (x0, y0) = (map.x[0] + i as f64 * dx, map.y[0] + j as f64 * dy);
            let v = map.path_length[k];
            let mut c = if v.is_finite() {
                traffic(scale(v))
            } else {
                RGBColor(128, 128, 128)
            };
            if map.collision[k] {
                c = RGBColor(c.0 / 3, c.1 / 3, c.2 / 3);
            }
            Rectangle::new([(x0, y0), (x0 + dx, y0 + dy)], c.filled())
        }))?;
        let mut outline = map.outline.to_vec();
        if let Some(&first) = outline.first() {
            outline.push(first);
        }
        chart.draw_series(std::iter::once(PathElement::new(
            outline,
            BLACK.stroke_width(3),
        )))?;
        let (gx, gy) = map.grasp;
        let half = 0.04;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![
                (gx - half * map.closing.0, gy - half * map.closing.1),
                (gx + half * map.closing.0, gy + half * map.closing.1),
            ],
            BLUE.stroke_width(3),
        )))?;
        chart.draw_series(std::iter::once(Circle::new((gx, gy), 6, BLUE.filled())))?;
        // The colour bar.
        let mut legend = ChartBuilder::on(&bar)
            .margin_top(16)
            .margin_bottom(60)
            .margin_right(70)
            .y_label_area_size(0)
            .right_y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, lo..hi)?;
        legend
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("path length (m)")
            .label_style(("sans-serif", 14))
            .draw()?;
        let n = 100;
        legend.draw_series((0..n).map(|k| {
            let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let (va, vb) = (lo + a * (hi - lo), lo + b * (hi - lo));
            Rectangle::new([(0.0, va), (1.0, vb)], traffic(a).filled())
        }))?;
        Ok(())
    })
}

fn panel(area: &Area, series: &[Series], unit: &str, dt: f64) -> Drawn {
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
    legend(&mut chart)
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

    #[test]
    fn writes_line_panels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("training.png");
        let line = |label: &str, k: f64| Line {
            label: label.into(),
            points: (1..=4).map(|e| (e as f64, k / e as f64)).collect(),
        };
        let panels = [
            Panel {
                y_label: "L1 (m)".into(),
                lines: vec![line("train", 0.1), line("val", 0.12)],
            },
            Panel {
                y_label: "AUROC".into(),
                lines: vec![line("val", 1.0)],
            },
        ];
        line_panels(&path, "training", "epoch", &panels).unwrap();
        assert!(std::fs::read(&path).unwrap().starts_with(b"\x89PNG"));
    }

    #[test]
    fn writes_a_cost_map_and_rejects_a_wrong_grid() {
        let (nx, ny) = (20, 16);
        let values: Vec<f64> = (0..nx * ny)
            .map(|k| ((k % nx) as f64 - 10.0).hypot((k / nx) as f64 - 8.0) * 0.01)
            .collect();
        let collision: Vec<bool> = values.iter().map(|v| *v < 0.02).collect();
        let outline = [(-0.02, -0.02), (0.02, -0.02), (0.02, 0.02), (-0.02, 0.02)];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.png");
        let mut map = CostMap {
            x: [-0.2, 0.2],
            y: [-0.16, 0.16],
            nx,
            ny,
            path_length: &values,
            collision: &collision,
            outline: &outline,
            grasp: (0.0, 0.0),
            closing: (1.0, 0.0),
        };
        cost_map(&path, "box_a", &map).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        map.nx = 21;
        let e = cost_map(&dir.path().join("bad.png"), "bad", &map).unwrap_err();
        assert!(e.to_string().contains("bad.png"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
