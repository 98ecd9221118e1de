//! Text for the bitmap plots. plotters' ab_glyph text drawing puts each glyph's pixel box at the
//! pen position and so drops the glyph's left side bearing: letters after a narrow-bearing one
//! drift apart ("err or", "dist ance"). [`GlyphText`] wraps a backend and lays text out with the
//! bearings and the font's kerning pairs; every other drawing call passes through unchanged.

use ab_glyph::{point, Font, FontRef, OutlinedGlyph, ScaleFont};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};
use std::sync::OnceLock;

/// The plots' font (the one `plot::register_font` gives plotters), parsed once.
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT).ok())
        .as_ref()
}

/// A line of text laid out at pixel height `size`: its outlined glyphs (in coordinates whose
/// origin is the top-left corner of the line box) and the box's width and height.
struct Line {
    glyphs: Vec<OutlinedGlyph>,
    width: f32,
    height: f32,
}

fn layout(font: &FontRef<'static>, size: f32, text: &str) -> Line {
    let scaled = font.as_scaled(size);
    let baseline = scaled.ascent();
    let mut pen = 0.0f32;
    let mut prev = None;
    let mut glyphs = Vec::new();
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            pen += scaled.kern(p, id);
        }
        prev = Some(id);
        // The glyph is positioned at the pen; its outline keeps its own side bearing.
        if let Some(g) = font.outline_glyph(id.with_scale_and_position(size, point(pen, baseline))) {
            glyphs.push(g);
        }
        pen += scaled.h_advance(id);
    }
    Line {
        glyphs,
        width: pen,
        height: scaled.ascent() - scaled.descent(),
    }
}

/// A drawing backend whose text is laid out by [`layout`]; the rest is `B`'s.
pub(crate) struct GlyphText<B>(pub B);

impl<B: DrawingBackend> DrawingBackend for GlyphText<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.present()
    }
    fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_pixel(p, c)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<B::ErrorType>> {
        match font() {
            Some(f) => {
                let line = layout(f, style.size() as f32, text);
                Ok((line.width.ceil() as u32, line.height.ceil() as u32))
            }
            None => self.0.estimate_text_size(text, style),
        }
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        let Some(f) = font() else {
            return self.0.draw_text(text, style, pos);
        };
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let line = layout(f, style.size() as f32, text);
        let (width, height) = (line.width.round() as i32, line.height.round() as i32);
        // The anchor and rotation rules of plotters' own text drawing.
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let transform = style.transform();
        let (w, h) = self.get_size();
        let mut result = Ok(());
        for g in &line.glyphs {
            let min = g.px_bounds().min;
            g.draw(|x, y, coverage| {
                if result.is_err() || coverage <= 0.0 {
                    return;
                }
                let (x, y) = transform.transform(min.x as i32 + x as i32 + dx, min.y as i32 + y as i32 + dy);
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    let c = BackendColor {
                        alpha: color.alpha * coverage.min(1.0) as f64,
                        rgb: color.rgb,
                    };
                    result = self.0.draw_pixel((x, y), c);
                }
            });
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letters_keep_their_side_bearings_and_kerning() {
        let f = font().expect("the built-in font parses");
        let size = 20.0;
        let text = "error distance";
        let line = layout(f, size, text);
        let scaled = f.as_scaled(size);
        // The pen walk of the font's own metrics, done apart from `layout`.
        let (mut pen, mut prev, mut bearing_px) = (0.0f32, None, 0.0f32);
        let mut glyphs = line.glyphs.iter();
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(p) = prev {
                pen += scaled.kern(p, id);
            }
            prev = Some(id);
            if c != ' ' {
                let g = glyphs.next().expect("one outline per visible letter");
                let left = g.px_bounds().min.x;
                let expected = pen + scaled.h_side_bearing(id);
                assert!(
                    (left - expected).abs() <= 1.0,
                    "'{c}' starts at {left}, expected {expected}"
                );
                bearing_px = bearing_px.max(left - pen);
            }
            pen += scaled.h_advance(id);
        }
        assert!(glyphs.next().is_none());
        assert!((line.width - pen).abs() < 1e-3);
        // Plotters' rule (outline box at the pen) would be off by this much on some letter.
        assert!(bearing_px >= 1.0, "largest left bearing {bearing_px} px");
    }

    #[test]
    fn rotated_text_is_drawn_inside_the_bitmap() {
        use plotters::prelude::*;
        crate::eval::plot::register_font().unwrap();
        let (w, h) = (120u32, 160u32);
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        {
            let root = GlyphText(BitMapBackend::with_buffer(&mut rgb, (w, h))).into_drawing_area();
            let style = TextStyle::from(("sans-serif", 20).into_font())
                .transform(FontTransform::Rotate270)
                .color(&BLACK);
            root.draw_text("distance", &style, (60, 120)).unwrap();
            root.present().unwrap();
        }
        // Ink only in a narrow vertical band above the anchor: the text runs upwards.
        let mut xs = vec![];
        let mut ys = vec![];
        for y in 0..h {
            for x in 0..w {
                if rgb[((y * w + x) * 3) as usize] < 128 {
                    xs.push(x);
                    ys.push(y);
                }
            }
        }
        assert!(!xs.is_empty(), "nothing drawn");
        let (x0, x1) = (*xs.iter().min().unwrap(), *xs.iter().max().unwrap());
        let (y0, y1) = (*ys.iter().min().unwrap(), *ys.iter().max().unwrap());
        assert!(x1 - x0 <= 24, "band {x0}..{x1} is too wide for one rotated line");
        assert!(y1 - y0 >= 50 && y1 <= 121, "text spans y {y0}..{y1}");
    }
}
