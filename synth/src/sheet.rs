//! Contact sheets: a grid of images with their landmarks drawn, visible points in green and
//! hidden (occluded or self-occluded) points in red, to check a dataset by eye.

use facecap::Shape;
use image::{imageops, Rgb, RgbImage};

/// One tile: an image, its landmarks (0-based pixels) and per-landmark visibility.
pub struct Tile {
    pub image: RgbImage,
    pub landmarks: Shape,
    pub visible: Vec<bool>,
}

pub const VISIBLE: Rgb<u8> = Rgb([40, 230, 60]);
pub const HIDDEN: Rgb<u8> = Rgb([240, 40, 40]);

fn dot(img: &mut RgbImage, p: [f32; 2], r: i64, colour: Rgb<u8>) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            if (x - cx).pow(2) + (y - cy).pow(2) <= r * r && x >= 0 && y >= 0 && x < w && y < h {
                img.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
}

/// Draws the landmarks onto a copy of the tile's image.
pub fn annotate(tile: &Tile, radius: i64) -> RgbImage {
    let mut img = tile.image.clone();
    for (i, p) in tile.landmarks.points().enumerate() {
        if p[0].is_finite() && p[1].is_finite() {
            let seen = tile.visible.get(i).copied().unwrap_or(true);
            dot(&mut img, p, radius, if seen { VISIBLE } else { HIDDEN });
        }
    }
    img
}

/// A grid `cols` tiles wide, each tile scaled to `cell x cell` pixels, with a 2-pixel border.
pub fn contact_sheet(tiles: &[Tile], cols: usize, cell: u32) -> RgbImage {
    let cols = cols.max(1);
    let rows = tiles.len().div_ceil(cols).max(1);
    let gap = 2u32;
    let mut sheet = RgbImage::from_pixel(
        cols as u32 * (cell + gap) + gap,
        rows as u32 * (cell + gap) + gap,
        Rgb([20, 20, 20]),
    );
    for (k, tile) in tiles.iter().enumerate() {
        let side = tile.image.width().max(tile.image.height()).max(1);
        let radius = (side as f32 / cell as f32 * 1.2).round().max(1.0) as i64;
        let marked = annotate(tile, radius);
        // Keep the aspect: the longer side fills the cell, the shorter one is centred.
        let (iw, ih) = (tile.image.width().max(1), tile.image.height().max(1));
        let (sw, sh) = ((cell * iw / side).max(1), (cell * ih / side).max(1));
        let scaled = imageops::resize(&marked, sw, sh, imageops::FilterType::Triangle);
        let x = gap + (k % cols) as u32 * (cell + gap) + (cell - sw) / 2;
        let y = gap + (k / cols) as u32 * (cell + gap) + (cell - sh) / 2;
        imageops::overlay(&mut sheet, &scaled, x as i64, y as i64);
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn landmarks_are_drawn_in_their_visibility_colour() {
        let tile = Tile {
            image: RgbImage::new(20, 20),
            landmarks: Shape::from_points(&[[5.0, 5.0], [14.0, 12.0]]),
            visible: vec![true, false],
        };
        let img = annotate(&tile, 1);
        assert_eq!(*img.get_pixel(5, 5), VISIBLE);
        assert_eq!(*img.get_pixel(14, 12), HIDDEN);
        assert_eq!(*img.get_pixel(10, 0), Rgb([0, 0, 0]));
        let sheet = contact_sheet(&[tile], 3, 40);
        assert_eq!(sheet.dimensions(), (3 * 42 + 2, 42 + 2));
    }

    #[test]
    fn wide_tiles_keep_their_aspect() {
        let tile = Tile {
            image: RgbImage::from_pixel(64, 32, Rgb([200, 200, 200])),
            landmarks: Shape::from_points(&[]),
            visible: vec![],
        };
        let sheet = contact_sheet(&[tile], 1, 40);
        // 40 x 20 of grey, centred: rows 2..12 and 32..42 stay the sheet's background.
        assert_eq!(*sheet.get_pixel(20, 5), Rgb([20, 20, 20]));
        assert_eq!(*sheet.get_pixel(20, 22), Rgb([200, 200, 200]));
        assert_eq!(*sheet.get_pixel(20, 38), Rgb([20, 20, 20]));
    }
}
