//! `grf.svg`: measured vs predicted ground reaction over time, one panel per quantity, the
//! stances shaded.

use std::path::Path;

use plotters::prelude::*;

use crate::outputs::Prediction;
use crate::trial::{Stance, Trial};

/// A prediction to draw, with its legend label.
pub struct Run<'a> {
    pub label: String,
    pub prediction: &'a Prediction,
}

/// One panel's axes, the layout every plot here shares: caption, x and y ranges, axis labels
/// (x, y), no minor grid.
fn panel_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (x_desc, y_desc): (&str, &str),
) -> Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err(path))?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).light_line_style(WHITE.mix(0.0)).draw().map_err(err(path))?;
    Ok(chart)
}

/// Every `DECIMATE`-th sample is drawn (1 ms at 2000 Hz: visually identical, half the file).
const DECIMATE: usize = 2;

const PREDICTION_COLORS: [RGBColor; 4] = [RGBColor(214, 39, 40), RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

struct Panel {
    title: &'static str,
    unit: &'static str,
    /// Measured values (NaN where undefined).
    measured: Vec<f64>,
    /// Output name of the prediction.
    output: &'static str,
    /// Predicted values are drawn only where `grf.cop_valid`.
    cop: bool,
    scale: f64,
}

/// Polyline pieces through the samples where `y` is finite (and `keep`).
fn segments(x: &[f64], y: &[f64], keep: impl Fn(usize) -> bool) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for k in (0..x.len()).step_by(DECIMATE) {
        if y[k].is_finite() && keep(k) {
            current.push((x[k], y[k]));
        } else if !current.is_empty() {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = 0.05 * (hi - lo).max(1e-9);
    (lo - pad, hi + pad)
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> String + '_ {
    move |e| format!("cannot draw {}: {e:?}", path.display())
}

/// Draws the vertical (Fy), AP (Fx), ML (Fz) force and COP x, COP z panels.
pub fn plot_grf(path: &Path, trial: &Trial, runs: &[Run<'_>], stances: &[Stance]) -> Result<(), String> {
    let n = trial.len();
    let g = &trial.grf;
    let panels = [
        Panel { title: "Vertical force Fy", unit: "N", measured: g.fy.clone(), output: "grf.force.y", cop: false, scale: 1.0 },
        Panel { title: "Anterior-posterior force Fx", unit: "N", measured: g.fx.clone(), output: "grf.force.x", cop: false, scale: 1.0 },
        Panel { title: "Medio-lateral force Fz", unit: "N", measured: g.fz.clone(), output: "grf.force.z", cop: false, scale: 1.0 },
        Panel { title: "Centre of pressure x (forward)", unit: "cm", measured: g.copx.iter().map(|v| 100.0 * v).collect(), output: "grf.cop.x", cop: true, scale: 100.0 },
        Panel { title: "Centre of pressure z (right)", unit: "cm", measured: g.copz.iter().map(|v| 100.0 * v).collect(), output: "grf.cop.z", cop: true, scale: 100.0 },
    ];

    let root = SVGBackend::new(path, (1200, 1900)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let (header, body) = root.split_vertically(50);
    header
        .titled(
            "FootContact FMU on the bundled walking trial (right foot): measured vs predicted; grey = stances (1: calibration, 2: held out)",
            ("sans-serif", 18),
        )
        .map_err(err(path))?;
    let areas = body.split_evenly((panels.len(), 1));
    let (x0, x1) = (trial.start_time(), trial.end_time());

    for (area, panel) in areas.iter().zip(&panels) {
        let predicted: Vec<(Vec<f64>, Vec<bool>)> = runs
            .iter()
            .map(|r| {
                let y: Vec<f64> = r.prediction.full_column(panel.output, n).iter().map(|v| v * panel.scale).collect();
                (y, r.prediction.full_cop_valid(n))
            })
            .collect();
        let shown = predicted.iter().flat_map(|(y, valid)| {
            y.iter().enumerate().filter(move |(k, _)| !panel.cop || valid[*k]).map(|(_, v)| *v)
        });
        let (y0, y1) = range(panel.measured.iter().copied().chain(shown));

        let mut chart = panel_chart(area, path, panel.title, (x0, x1), (y0, y1), ("time (s)", panel.unit))?;
        chart
            .draw_series(
                stances
                    .iter()
                    .map(|s| Rectangle::new([(s.start, y0), (s.end, y1)], RGBColor(200, 200, 200).mix(0.35).filled())),
            )
            .map_err(err(path))?;
        if y0 < 0.0 && y1 > 0.0 {
            chart
                .draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], RGBColor(150, 150, 150).stroke_width(1)))
                .map_err(err(path))?;
        }

        let t = &trial.time;
        for (i, piece) in segments(t, &panel.measured, |_| true).into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(piece, BLACK.stroke_width(2))).map_err(err(path))?;
            if i == 0 {
                s.label("measured (force plate)")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
            }
        }
        for (r, (run, (y, valid))) in runs.iter().zip(&predicted).enumerate() {
            let color = PREDICTION_COLORS[r % PREDICTION_COLORS.len()];
            for (i, piece) in segments(t, y, |k| !panel.cop || valid[k]).into_iter().enumerate() {
                let s = chart.draw_series(LineSeries::new(piece, color.stroke_width(1))).map_err(err(path))?;
                if i == 0 {
                    s.label(run.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperMiddle)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err(path))?;
    }
    root.present().map_err(err(path))?;
    Ok(())
}


/// One line of a [`LinePanel`].
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(label: &str, points: Vec<(f64, f64)>) -> Series {
        Series { label: label.into(), points }
    }
}

/// A panel of lines sharing the x axis of the figure.
pub struct LinePanel {
    pub title: &'static str,
    pub y_label: &'static str,
    pub series: Vec<Series>,
}

const LINE_COLORS: [RGBColor; 5] = [RGBColor(0, 0, 0), RGBColor(214, 39, 40), RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// Panels of x–y lines (the first series black: the measurement), one under the other.
pub fn plot_lines(path: &Path, title: &str, panels: &[LinePanel], x_label: &str) -> Result<(), String> {
    let root = SVGBackend::new(path, (1200, 60 + 380 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let (header, body) = root.split_vertically(50);
    header.titled(title, ("sans-serif", 18)).map_err(err(path))?;
    let areas = body.split_evenly((panels.len(), 1));
    let all_x = || panels.iter().flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)));
    let (x0, x1) = range(all_x());
    for (area, panel) in areas.iter().zip(panels) {
        let (y0, y1) = range(panel.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)));
        let mut chart = panel_chart(area, path, panel.title, (x0, x1), (y0, y1), (x_label, panel.y_label))?;
        for (i, s) in panel.series.iter().enumerate() {
            let color = LINE_COLORS[i % LINE_COLORS.len()];
            let points: Vec<(f64, f64)> = s.points.iter().step_by(DECIMATE).copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(if i == 0 { 2 } else { 1 })))
                .map_err(err(path))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(err(path))?;
    }
    root.present().map_err(err(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_break_at_nan_and_at_rejected_samples() {
        let x: Vec<f64> = (0..12).map(f64::from).collect();
        let mut y = vec![1.0; 12];
        y[4] = f64::NAN;
        // DECIMATE = 2: samples 0, 2, (4 NaN), 6, (8 rejected), 10
        let s = segments(&x, &y, |k| k != 8);
        assert_eq!(s, vec![vec![(0.0, 1.0), (2.0, 1.0)], vec![(6.0, 1.0)], vec![(10.0, 1.0)]]);
        assert_eq!(range([1.0, f64::NAN, 3.0].into_iter()), (0.9, 3.1));
        assert_eq!(range([f64::NAN].into_iter()), (-1.0, 1.0));
    }

    #[test]
    fn draws_an_svg_with_measured_data_and_a_prediction() {
        let trial = Trial::load_bundled().unwrap();
        let mut p = Prediction::new(0, trial.len());
        for k in 0..trial.len() {
            let mut r = [0.0; crate::outputs::REAL_OUTPUT_COUNT];
            r[1] = 0.9 * trial.grf.fy[k];
            p.push(trial.time[k], r, trial.grf.in_stance[k], 0);
        }
        let d = std::env::temp_dir().join(format!("footcontact_cli_plot_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let path = d.join("grf.svg");
        plot_grf(&path, &trial, &[Run { label: "test run".into(), prediction: &p }], &crate::trial::STANCES).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..100]);
        assert!(svg.contains("Vertical force Fy"));
        assert!(svg.contains("test run"));
        assert!(svg.contains("measured (force plate)"));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
