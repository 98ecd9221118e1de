//! Line plots of per-frame series (error per frame, expression coefficients over time,
//! latency), as PNG, with the same font as the CED plots.

use super::glyphs::GlyphText;
use super::plot::encode_png;
use super::plot::register_font;
use crate::io::write_atomic_bytes;
use crate::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const SIZE: (u32, u32) = (1000, 420);

/// One named series of `(x, y)` points; a NaN `y` breaks the line (a lost frame, say).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// A line plot of several series.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

impl SeriesPlot {
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let finite = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in finite {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let pad = 0.05 * (y1 - y0).max(1e-9);
        ((x0, x1.max(x0 + 1.0)), (y0 - pad, y1 + pad))
    }

    /// The plot as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        register_font()?;
        let err = |e: &dyn std::fmt::Display| Error::numerical("plot", e.to_string());
        let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        {
            let root = GlyphText(BitMapBackend::with_buffer(&mut rgb, SIZE)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&e))?;
            let ((x0, x1), (y0, y1)) = self.ranges();
            let mut chart = ChartBuilder::on(&root)
                .caption(&self.title, ("sans-serif", 22))
                .margin(12)
                .margin_right(30)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(("sans-serif", 15))
                .light_line_style(BLACK.mix(0.06))
                .draw()
                .map_err(|e| err(&e))?;
            for (k, s) in self.series.iter().enumerate() {
                let colour = PALETTE[k % PALETTE.len()];
                // split at NaN so gaps stay gaps
                let mut first = true;
                for run in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())) {
                    if run.is_empty() {
                        continue;
                    }
                    let drawn = chart
                        .draw_series(LineSeries::new(run.iter().copied(), colour.stroke_width(2)))
                        .map_err(|e| err(&e))?;
                    if first {
                        drawn.label(s.label.clone()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                        });
                        first = false;
                    }
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .label_font(("sans-serif", 15))
                .draw()
                .map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))?;
        }
        encode_png(SIZE, rgb)
    }

    /// Writes `<stem>.png` atomically.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<()> {
        write_atomic_bytes(dir.join(format!("{stem}.png")), &self.to_png()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_lines_with_gaps() {
        let p = SeriesPlot {
            title: "per frame".into(),
            x_label: "frame".into(),
            y_label: "NME (%)".into(),
            series: vec![Series {
                label: "tracked".into(),
                points: (0..50)
                    .map(|i| (i as f64, if i == 20 { f64::NAN } else { (i as f64 * 0.3).sin() }))
                    .collect(),
            }],
        };
        let img = image::load_from_memory(&p.to_png().unwrap()).unwrap().into_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        let blue = img.pixels().filter(|px| px.0[2] > 150 && px.0[0] < 80).count();
        assert!(blue > 300, "{blue} curve pixels");
    }
}
