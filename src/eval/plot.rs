//! CED plots (thesis Fig. 3.4): one curve per method, the failure threshold marked, as PNG and
//! SVG. Text uses the Ubuntu Light font from `epaint_default_fonts`, registered with plotters'
//! ab_glyph backend, because no system fonts can be assumed.

use super::benchmark::{Evaluation, Subset};
use super::glyphs::GlyphText;
use crate::io::write_atomic_bytes;
use crate::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 640);
const THRESHOLD_COLOUR: RGBColor = RGBColor(60, 60, 60);
/// Curve colours that all stand out on white (Tableau 10 with its light yellow-green and cyan
/// replaced by black and teal): plotters' Palette99 starts with a yellow that vanishes on white.
const CURVE_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(0, 0, 0),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(0, 128, 128),
    RGBColor(127, 127, 127),
];
/// Height of one legend line in the strip under the chart.
const LEGEND_LINE: u32 = 24;
/// The chart keeps at least this height however many curves the legend lists.
const MIN_CHART_HEIGHT: u32 = 400;

/// The share of errors a CED's x range must hold: past it the curves would leave the plot.
const RANGE_SHARE: f64 = 0.9;

/// The x range of a CED: `at_least` (the failure threshold's range) when it holds
/// [`RANGE_SHARE`] of the finite errors, else the next 1-2-2.5-5 step above their 90th percentile,
/// so most of a plot is not empty when most errors lie beyond the threshold.
pub fn ced_range(errors: &[f64], at_least: f64) -> f64 {
    let mut e: Vec<f64> = errors.iter().copied().filter(|v| v.is_finite()).collect();
    if e.is_empty() {
        return at_least;
    }
    e.sort_by(f64::total_cmp);
    let q = e[((RANGE_SHARE * e.len() as f64).ceil() as usize).clamp(1, e.len()) - 1];
    if q <= at_least {
        return at_least;
    }
    let decade = 10f64.powi(q.log10().floor() as i32);
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|m| m * decade)
        .find(|&v| v >= q)
        .unwrap_or(10.0 * decade);
    step.max(at_least)
}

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
        let errors: Vec<f64> = eval
            .methods
            .iter()
            .flat_map(|m| {
                subset
                    .indices
                    .iter()
                    .filter_map(|&i| m.errors[i].as_ref().map(|e| e.nme))
            })
            .collect();
        CedPlot {
            title: format!("CED on {} ({} images)", subset.name, subset.indices.len()),
            x_label: format!(
                "point-to-point error normalised by {} (%)",
                eval.spec.norm.describe()
            ),
            x_max: ced_range(&errors, eval.spec.ced_max),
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
        // The legend gets its own strip under the chart, so it never covers a curve.
        let (_, height) = root.dim_in_pixel();
        let strip = self.legend_strip().min(height.saturating_sub(MIN_CHART_HEIGHT));
        let (chart_area, legend_area) = root.split_vertically(height - strip);
        let mut chart = ChartBuilder::on(&chart_area)
            .caption(&self.title, (FONT, 26))
            .margin(18)
            .margin_right(36)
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
        let mut legend: Vec<(String, RGBColor, bool)> = vec![];
        if let Some(threshold) = self.threshold {
            let t = 100.0 * threshold;
            chart
                .draw_series(DashedLineSeries::new(
                    [(t, 0.0), (t, 1.0)],
                    8,
                    5,
                    THRESHOLD_COLOUR.stroke_width(2),
                ))
                .map_err(|e| err(&e))?;
            legend.push((format!("failure threshold {t}%"), THRESHOLD_COLOUR, true));
        }
        for (k, c) in self.curves.iter().enumerate() {
            let colour = CURVE_COLOURS[k % CURVE_COLOURS.len()];
            // Past the palette the colours come round again, dashed.
            let dashed = k >= CURVE_COLOURS.len();
            let line = self.polyline(&c.steps);
            if dashed {
                chart
                    .draw_series(DashedLineSeries::new(line, 10, 6, colour.stroke_width(3)))
                    .map_err(|e| err(&e))?;
            } else {
                chart
                    .draw_series(LineSeries::new(line, colour.stroke_width(3)))
                    .map_err(|e| err(&e))?;
            }
            legend.push((c.label.clone(), colour, dashed));
        }
        for (k, (label, colour, dashed)) in legend.iter().enumerate() {
            let y = 6 + (LEGEND_LINE as i32) * k as i32 + LEGEND_LINE as i32 / 2;
            let (x0, x1) = (90, 126);
            if *dashed {
                for x in (x0..x1).step_by(10) {
                    legend_area
                        .draw(&PathElement::new([(x, y), (x + 6, y)], colour.stroke_width(2)))
                        .map_err(|e| err(&e))?;
                }
            } else {
                legend_area
                    .draw(&PathElement::new([(x0, y), (x1, y)], colour.stroke_width(3)))
                    .map_err(|e| err(&e))?;
            }
            let style = TextStyle::from((FONT, 16).into_font()).pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            ));
            legend_area
                .draw(&Text::new(label.clone(), (x1 + 10, y), style))
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
        Ok(())
    }

    /// Height of the legend strip: one line per curve and the threshold.
    fn legend_strip(&self) -> u32 {
        let entries = self.curves.len() + usize::from(self.threshold.is_some());
        LEGEND_LINE * entries as u32 + 12
    }

    /// The image size: [`SIZE`], taller when the legend would leave the chart less than
    /// [`MIN_CHART_HEIGHT`].
    fn size(&self) -> (u32, u32) {
        (SIZE.0, SIZE.1.max(MIN_CHART_HEIGHT + self.legend_strip()))
    }

    /// The plot as SVG text.
    pub fn to_svg(&self) -> Result<String> {
        register_font()?;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, self.size()).into_drawing_area();
            self.draw(root)?;
        }
        Ok(svg)
    }

    /// The plot as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        register_font()?;
        let size = self.size();
        let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
        {
            let root = GlyphText(BitMapBackend::with_buffer(&mut rgb, size)).into_drawing_area();
            self.draw(root)?;
        }
        encode_png(size, rgb)
    }

    /// Writes `<stem>.png` and `<stem>.svg` atomically.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<()> {
        write_atomic_bytes(dir.join(format!("{stem}.png")), &self.to_png()?)?;
        write_atomic_bytes(dir.join(format!("{stem}.svg")), self.to_svg()?.as_bytes())
    }
}

/// A plotters RGB bitmap buffer of `size` encoded as PNG.
pub(crate) fn encode_png(size: (u32, u32), rgb: Vec<u8>) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(size.0, size.1, rgb)
        .ok_or_else(|| Error::numerical("plot", "bitmap buffer has the wrong size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::numerical("plot", e.to_string()))?;
    Ok(png)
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
                label: "method-A".into(),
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
        assert!(svg.contains("method-A"), "legend label");
    }

    #[test]
    fn many_curves_make_the_image_taller_and_keep_one_legend_row_each() {
        let mut p = plot();
        assert_eq!(p.size(), SIZE, "a short legend keeps the default size");
        p.curves = (0..17)
            .map(|k| CedCurve {
                label: format!("method-{k}"),
                steps: vec![(0.01 * (k + 1) as f64 / 4.0, 0.5), (0.09, 1.0)],
            })
            .collect();
        let (w, h) = p.size();
        assert_eq!(w, SIZE.0);
        assert_eq!(h, MIN_CHART_HEIGHT + LEGEND_LINE * 18 + 12);
        let img = image::load_from_memory(&p.to_png().unwrap()).unwrap().into_rgb8();
        assert_eq!((img.width(), img.height()), (w, h));
        // The last legend row (curve 16, the palette's 7th colour dashed) lies inside the image
        // and below the chart.
        let colour = CURVE_COLOURS[16 % CURVE_COLOURS.len()];
        // Row 17 of the strip (row 0 is the threshold), as `draw` places it.
        let row = h - (LEGEND_LINE * 18 + 12) + 6 + LEGEND_LINE * 17 + LEGEND_LINE / 2;
        let hits = (row.saturating_sub(3)..(row + 4).min(h))
            .flat_map(|y| (80..140).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 == [colour.0, colour.1, colour.2])
            .count();
        assert!(hits > 5, "legend sample of the last curve: {hits} pixels");
    }

    #[test]
    fn legend_sits_below_the_plot_area() {
        // The legend strip is the bottom rows; the chart's white plot area above it holds no
        // legend box: the row band just above the strip is free of the legend's frame colour.
        let png = plot().to_png().unwrap();
        let img = image::load_from_memory(&png).unwrap().into_rgb8();
        let strip = LEGEND_LINE * 2 + 12;
        let curve = CURVE_COLOURS[0];
        let in_strip = (SIZE.1 - strip..SIZE.1)
            .flat_map(|y| (0..SIZE.0).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 == [curve.0, curve.1, curve.2])
            .count();
        assert!(
            in_strip > 20,
            "legend sample of the first curve: {in_strip} pixels"
        );
    }

    #[test]
    fn ced_range_follows_the_data_when_most_errors_lie_beyond_the_threshold() {
        // Thesis-style default 10 %: kept when 90 % of the errors are within it.
        let small: Vec<f64> = (0..100).map(|i| 0.001 * i as f64).collect();
        assert_eq!(ced_range(&small, 0.1), 0.1);
        // Three quarters above 10 % (the quickstart case): 90th percentile 0.29 -> 0.5 (50 %).
        let big: Vec<f64> = (0..100).map(|i| 0.05 + 0.0025 * i as f64).collect();
        let q90 = big[89];
        assert!((q90 - 0.2725).abs() < 1e-12);
        assert_eq!(ced_range(&big, 0.1), 0.5);
        assert_eq!(ced_range(&[0.11, 0.12, 0.13], 0.1), 0.2);
        assert_eq!(ced_range(&[0.3, f64::INFINITY, f64::NAN], 0.1), 0.5);
        assert_eq!(ced_range(&[], 0.1), 0.1);
    }
}
