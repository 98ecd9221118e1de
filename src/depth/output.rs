//! What a reconstructed cluster leaves on disk: a 16-bit PNG depth map (mm, 0 = unknown), a
//! JSON sidecar (camera, cluster, frames used), a coloured PLY point cloud and novel-view
//! renders of the depth map (Fig. 5.5-5.6). Every file is written under a temporary name and
//! renamed.

use crate::face3d::Camera;
use crate::io::atomic::{write_atomic, write_atomic_bytes};
use crate::{Error, Result};
use image::{Rgb, RgbImage};
use nalgebra::{Rotation3, Vector3};
use std::io::Write;
use std::path::Path;

/// A depth map over a whole frame: camera-space z in mm, 0 where unknown.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthMap {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    pub camera: Camera,
}

impl DepthMap {
    pub fn known(&self) -> usize {
        self.depth.iter().filter(|d| **d > 0.0).count()
    }

    /// The camera-space point of pixel `(x, y)` (pinhole), if its depth is known.
    pub fn point(&self, x: usize, y: usize) -> Option<[f32; 3]> {
        let z = self.depth[y * self.width + x];
        (z > 0.0).then(|| {
            let c = &self.camera;
            [(x as f32 - c.cx) / c.fx * z, (y as f32 - c.cy) / c.fy * z, z]
        })
    }
}

fn encode_png(img: image::DynamicImage, path: &Path) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    Ok(bytes)
}

/// The depth map as a 16-bit grey PNG in whole millimetres (0 = unknown).
pub fn write_depth_png16(path: &Path, map: &DepthMap) -> Result<()> {
    let px: Vec<u16> = map
        .depth
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 {
                d.round().clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let img =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(map.width as u32, map.height as u32, px)
            .ok_or_else(|| Error::Dimension {
            context: format!("{}: depth map", path.display()),
            expected: map.width * map.height,
            got: map.depth.len(),
        })?;
    write_atomic_bytes(path, &encode_png(image::DynamicImage::ImageLuma16(img), path)?)
}

/// Reads a 16-bit depth PNG (mm, 0 = unknown) back as floats.
pub fn read_depth_png16(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let img = image::open(path).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    let g = img.to_luma16();
    let (w, h) = g.dimensions();
    Ok((w as usize, h as usize, g.pixels().map(|p| p[0] as f32).collect()))
}

/// An 8-bit colour-coded view of depths in `[near, far]` (near bright), unknown black.
pub fn depth_image(depth: &[f32], width: usize, height: usize, near: f32, far: f32) -> RgbImage {
    RgbImage::from_fn(width as u32, height as u32, |x, y| {
        let d = depth[y as usize * width + x as usize];
        if !(d > 0.0 && d.is_finite()) {
            return Rgb([0, 0, 0]);
        }
        let t = ((far - d) / (far - near).max(1e-3)).clamp(0.0, 1.0);
        // A blue (far) -> yellow (near) ramp.
        Rgb([
            (40.0 + 215.0 * t) as u8,
            (40.0 + 200.0 * t) as u8,
            (160.0 - 120.0 * t) as u8,
        ])
    })
}

/// An absolute-error map: black 0 mm, red at `scale_mm` and beyond, grey where not scored.
pub fn error_image(
    est: &[f32],
    truth: &[f32],
    scored: &[bool],
    width: usize,
    height: usize,
    scale_mm: f32,
) -> RgbImage {
    RgbImage::from_fn(width as u32, height as u32, |x, y| {
        let i = y as usize * width + x as usize;
        if !scored[i] {
            return Rgb([60, 60, 60]);
        }
        if est[i].is_nan() || est[i] <= 0.0 {
            return Rgb([0, 0, 255]);
        }
        let t = ((est[i] - truth[i]).abs() / scale_mm).clamp(0.0, 1.0);
        Rgb([(255.0 * t) as u8, (255.0 * t * 0.4) as u8, 0])
    })
}

/// The coloured point cloud (ASCII PLY, camera space, mm) of the known pixels.
pub fn write_ply(path: &Path, map: &DepthMap, colour: &RgbImage) -> Result<()> {
    if colour.width() as usize != map.width || colour.height() as usize != map.height {
        return Err(Error::Dimension {
            context: format!("{}: colour image against the depth map", path.display()),
            expected: map.width * map.height,
            got: (colour.width() * colour.height()) as usize,
        });
    }
    let n = map.known();
    write_atomic(path, |w: &mut dyn Write| {
        writeln!(
            w,
            "ply\nformat ascii 1.0\ncomment facecap depth map, camera space, mm"
        )?;
        writeln!(w, "element vertex {n}")?;
        writeln!(w, "property float x\nproperty float y\nproperty float z")?;
        writeln!(
            w,
            "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header"
        )?;
        for y in 0..map.height {
            for x in 0..map.width {
                if let Some(p) = map.point(x, y) {
                    let c = colour.get_pixel(x as u32, y as u32);
                    writeln!(
                        w,
                        "{:.2} {:.2} {:.2} {} {} {}",
                        p[0], p[1], p[2], c[0], c[1], c[2]
                    )?;
                }
            }
        }
        Ok(())
    })
}

/// The depth map's points, coloured from `colour`, seen from the same camera after the cloud
/// turns by `yaw_deg` about the vertical axis through `pivot` (camera space): a point splat
/// with a z-buffer, each point covering its nearest pixel and the three to its lower right (so
/// a turned surface shows no holes); among equal depths the later point in scan order wins,
/// which makes a zero turn reproduce the reference colours.
pub fn novel_view(map: &DepthMap, colour: &RgbImage, yaw_deg: f32, pivot: [f32; 3]) -> RgbImage {
    let (w, h) = (map.width, map.height);
    let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians());
    let pv = Vector3::new(pivot[0], pivot[1], pivot[2]);
    let mut zbuf = vec![f32::INFINITY; w * h];
    let mut out = RgbImage::from_pixel(w as u32, h as u32, Rgb([255, 255, 255]));
    let c = &map.camera;
    for y in 0..h {
        for x in 0..w {
            let Some(p) = map.point(x, y) else { continue };
            let q = rot * (Vector3::new(p[0], p[1], p[2]) - pv) + pv;
            if q.z <= 1.0 {
                continue;
            }
            let u = c.fx * q.x / q.z + c.cx;
            let v = c.fy * q.y / q.z + c.cy;
            let (u0, v0) = (u.round() as i64, v.round() as i64);
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (px, py) = (u0 + du, v0 + dv);
                if px < 0 || py < 0 || px >= w as i64 || py >= h as i64 {
                    continue;
                }
                let j = py as usize * w + px as usize;
                if q.z <= zbuf[j] {
                    zbuf[j] = q.z;
                    out.put_pixel(px as u32, py as u32, *colour.get_pixel(x as u32, y as u32));
                }
            }
        }
    }
    out
}

/// Writes an RGB image as PNG atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    write_atomic_bytes(
        path,
        &encode_png(image::DynamicImage::ImageRgb8(img.clone()), path)?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_png_round_trips_in_whole_millimetres() {
        let dir = tempfile::tempdir().unwrap();
        let map = DepthMap {
            width: 3,
            height: 2,
            depth: vec![0.0, 500.4, 612.6, f32::NAN, 1.0, 65535.0],
            camera: Camera::pinhole(100.0, 3, 2),
        };
        let p = dir.path().join("d.png");
        write_depth_png16(&p, &map).unwrap();
        let (w, h, d) = read_depth_png16(&p).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(d, vec![0.0, 500.0, 613.0, 0.0, 1.0, 65535.0]);
    }

    #[test]
    fn a_zero_turn_reproduces_the_colours_where_depth_is_known() {
        let (w, h) = (12, 10);
        let camera = Camera::pinhole(20.0, w as u32, h as u32);
        let depth = (0..w * h).map(|i| if i % 7 == 0 { 0.0 } else { 300.0 }).collect();
        let map = DepthMap {
            width: w,
            height: h,
            depth,
            camera,
        };
        let colour = RgbImage::from_fn(w as u32, h as u32, |x, y| Rgb([x as u8 * 10, y as u8 * 10, 7]));
        let view = novel_view(&map, &colour, 0.0, [0.0, 0.0, 300.0]);
        for y in 0..h {
            for x in 0..w {
                if map.depth[y * w + x] > 0.0 {
                    assert_eq!(
                        view.get_pixel(x as u32, y as u32),
                        colour.get_pixel(x as u32, y as u32),
                        "({x}, {y})"
                    );
                }
            }
        }
        // A turn moves the points: the image changes.
        assert_ne!(novel_view(&map, &colour, 20.0, [0.0, 0.0, 300.0]), view);
    }
}
