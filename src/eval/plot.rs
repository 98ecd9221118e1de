//! CED plots (thesis Fig. 3.4): one curve per method, the failure threshold marked, as PNG and
//! SVG. Text uses the Ubuntu Light font from `epaint_default_fonts`, registered with plotters'
//! ab_glyph backend, because no system fonts can be assumed.

use super::benchmark::{Evaluation, Subset};
use crate::io::write_atomic_bytes;
use crate::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 640);
const THRESHOLD_COLOUR: RGBColor = RGBColor(60, 60, 60);

/// Registers the plotting font once per process.
pub(crate) fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::numerical(
            "plot",
            "the built-in font could not be registered",
        ))
    }
}

/// One curve of the plot.
#[derive(Clone, Debug, PartialEq)]
pub struct CedCurve {
    pub label: String,
    /// `(error, fraction)` corners of the exact step function.
    pub steps: Vec<(f64, f64)>,
}

/// What a CED plot shows.
#[derive(Clone, Debug, PartialEq)]
pub struct CedPlot {
    pub title: String,
    pub x_label: String,
    pub x_max: f64,
    /// The failure threshold, marked when there is one.
    pub threshold: Option<f64>,
    pub curves: Vec<CedCurve>,
}

impl CedPlot {
    /// The CED of every method of `eval` on `subset`, errors shown in percent.
    pub fn from_evaluation(eval: &Evaluation, subset: &Subset) -> CedPlot {
        let curves = eval
            .methods
            .iter()
            .map(|m| {
                let s = m.stats(&subset.indices, eval.spec.threshold);
                CedCurve {
                    label: format!("{} (mean {:.2}%, AUC {:.3})", m.name, 100.0 * s.mean, s.auc),
                    steps: m.ced(&subset.indices).steps(),
                }
            })
            .collect();
        CedPlot {
            title: format!("CED on {} ({} images)", subset.name, subset.indices.len()),
            x_label: format!(
                "point-to-point error normalised by {} (%)",
                eval.spec.norm.describe()
            ),
            x_max: eval.spec.ced_max,
            threshold: Some(eval.spec.threshold),
            curves,
        }
    }

    /// The polyline drawn for a curve: the step function from (0, 0), clipped at `x_max`.
    fn polyline(&self, steps: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut pts = vec![(0.0, 0.0)];
        let mut level = 0.0;
        for &(e, f) in steps {
            if e > self.x_max {
                break;
            }
            pts.push((100.0 * e, level));
            pts.push((100.0 * e, f));
            level = f;
        }
        pts.push((100.0 * self.x_max, level));
        pts
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: &dyn std::fmt::Display| Error::numerical("plot", e.to_string());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, (FONT, 26))
            .margin(18)
            .x_label_area_size(56)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..100.0 * self.x_max, 0.0..1.0)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc("fraction of images")
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(RGBColor(242, 242, 242))
            .draw()
            .map_err(|e| err(&e))?;
        if let Some(threshold) = self.threshold {
            let t = 100.0 * threshold;
            chart
                .draw_series(DashedLineSeries::new(
                    [(t, 0.0), (t, 1.0)],
                    8,
                    5,
                    THRESHOLD_COLOUR.stroke_width(2),
                ))
                .map_err(|e| err(&e))?
                .label(format!("threshold {t}%"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 24, y)], THRESHOLD_COLOUR.stroke_width(2)));
        }
        for (k, c) in self.curves.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(self.polyline(&c.steps), colour.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(&c.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
        Ok(())
    }

    /// The plot as SVG text.
    pub fn to_svg(&self) -> Result<String> {
        register_font()?;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
            self.draw(root)?;
        }
        Ok(svg)
    }

    /// The plot as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        register_font()?;
        let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
            self.draw(root)?;
        }
        let img = image::RgbImage::from_raw(SIZE.0, SIZE.1, rgb)
            .ok_or_else(|| Error::numerical("plot", "bitmap buffer has the wrong size"))?;
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| Error::numerical("plot", e.to_string()))?;
        Ok(png)
    }

    /// Writes `<stem>.png` and `<stem>.svg` atomically.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<()> {
        write_atomic_bytes(dir.join(format!("{stem}.png")), &self.to_png()?)?;
        write_atomic_bytes(dir.join(format!("{stem}.svg")), self.to_svg()?.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plot() -> CedPlot {
        CedPlot {
            title: "CED test".into(),
            x_label: "error (%)".into(),
            x_max: 0.1,
            threshold: Some(0.08),
            curves: vec![CedCurve {
                label: "A".into(),
                steps: vec![(0.02, 0.25), (0.04, 0.5), (0.2, 0.75)],
            }],
        }
    }

    #[test]
    fn polyline_is_the_step_function_clipped_at_x_max() {
        let p = plot();
        let line = p.polyline(&p.curves[0].steps);
        assert_eq!(
            line,
            vec![
                (0.0, 0.0),
                (2.0, 0.0),
                (2.0, 0.25),
                (4.0, 0.0 + 0.25),
                (4.0, 0.5),
                (10.0, 0.5)
            ]
        );
    }

    #[test]
    fn renders_png_and_svg_with_text() {
        let p = plot();
        let png = p.to_png().unwrap();
        let img = image::load_from_memory(&png).unwrap().into_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        // Not blank: the curve and the axes put dark pixels on the white background.
        let dark = img.pixels().filter(|px| px.0.iter().all(|&c| c < 128)).count();
        assert!(dark > 500, "{dark} dark pixels");
        let svg = p.to_svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("CED test") && svg.contains("threshold 8%"));
    }
}
