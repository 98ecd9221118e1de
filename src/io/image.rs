//! Image loading with errors that name the file: unreadable, truncated and unsupported files
//! are reported, never a panic (decoders run under `catch_unwind` as a last guard).

use crate::{Error, Result};
use image::{DynamicImage, GrayImage, ImageFormat, ImageReader, RgbImage};
use std::path::Path;

/// The extensions a dataset scan treats as images (lower case).
pub const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "bmp"];

/// Whether `path` has one of [`IMAGE_EXTENSIONS`] (case-insensitive).
pub fn is_image_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

fn image_error(path: &Path, msg: impl std::fmt::Display) -> Error {
    Error::Image {
        path: path.to_path_buf(),
        msg: msg.to_string(),
    }
}

/// Decodes any supported image (format sniffed from the content, not the extension).
pub fn load_dynamic(path: impl AsRef<Path>) -> Result<DynamicImage> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    sniff_format(&bytes, path)?;
    let decoded = std::panic::catch_unwind(|| {
        let reader = ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())?;
        match reader.format() {
            None => return Err(describe_non_image(&bytes)),
            // The JPEG decoder fills a cut-off scan with grey instead of failing, so a missing
            // end-of-image marker (FF D9) is the only sign of truncation.
            Some(ImageFormat::Jpeg) if !has_jpeg_end(&bytes) => {
                return Err("truncated JPEG (no end-of-image marker)".to_string())
            }
            _ => {}
        }
        reader.decode().map_err(|e| e.to_string())
    });
    match decoded {
        Ok(Ok(img)) if img.width() > 0 && img.height() > 0 => Ok(img),
        Ok(Ok(_)) => Err(image_error(path, "image has zero size")),
        Ok(Err(msg)) => Err(image_error(path, msg)),
        Err(_) => Err(image_error(path, "decoder failed (corrupt or truncated file)")),
    }
}

/// The format from the file's first bytes (never its extension: a text file named `.jpg` is
/// text, not a truncated JPEG); an error saying what the file is otherwise.
fn sniff_format(head: &[u8], path: &Path) -> Result<ImageFormat> {
    image::guess_format(head).map_err(|_| image_error(path, describe_non_image(head)))
}

/// What a file that is no supported image looks like: empty, text, or which bytes it starts with.
fn describe_non_image(head: &[u8]) -> String {
    if head.is_empty() {
        return "empty file (0 bytes), not an image".to_string();
    }
    let sample = &head[..head.len().min(32)];
    let printable = sample
        .iter()
        .all(|&b| b == b'\n' || b == b'\r' || b == b'\t' || (0x20..0x7f).contains(&b));
    if printable {
        let text: String = String::from_utf8_lossy(sample).chars().take(24).collect();
        return format!(
            "a text file, not an image (starts with {:?}); expected PNG, JPEG or BMP",
            text.trim_end()
        );
    }
    let hex: Vec<String> = sample.iter().take(8).map(|b| format!("{b:02x}")).collect();
    format!("not a PNG, JPEG or BMP image (first bytes {})", hex.join(" "))
}

/// The first `n` bytes of a file (fewer if it is shorter).
fn file_head(path: &Path, n: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let io = |e| Error::io(path, e);
    let f = std::fs::File::open(path).map_err(io)?;
    let mut head = Vec::with_capacity(n as usize);
    f.take(n).read_to_end(&mut head).map_err(io)?;
    Ok(head)
}

/// An FF D9 marker among the last bytes (some writers pad after it).
fn has_jpeg_end(bytes: &[u8]) -> bool {
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    tail.windows(2).any(|w| w == [0xFF, 0xD9])
}

/// The last `n` bytes of a file (fewer if it is shorter).
fn file_tail(path: &Path, n: u64) -> Result<Vec<u8>> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e| Error::io(path, e);
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(n))).map_err(io)?;
    let mut tail = Vec::with_capacity(n as usize);
    f.read_to_end(&mut tail).map_err(io)?;
    Ok(tail)
}

/// Loads an image as 8-bit grey (luma).
pub fn load_gray(path: impl AsRef<Path>) -> Result<GrayImage> {
    Ok(load_dynamic(path)?.into_luma8())
}

/// Loads an image as 8-bit RGB.
pub fn load_rgb(path: impl AsRef<Path>) -> Result<RgbImage> {
    Ok(load_dynamic(path)?.into_rgb8())
}

/// Width and height from the file header only (cheap; used when scanning a dataset).
pub fn image_dimensions(path: impl AsRef<Path>) -> Result<(u32, u32)> {
    let path = path.as_ref();
    let format = sniff_format(&file_head(path, 64)?, path)?;
    if format == ImageFormat::Jpeg && !has_jpeg_end(&file_tail(path, 64)?) {
        return Err(image_error(path, "truncated JPEG (no end-of-image marker)"));
    }
    let mut reader = ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    reader.set_format(format);
    match std::panic::catch_unwind(move || reader.into_dimensions()) {
        Ok(Ok((w, h))) if w > 0 && h > 0 => Ok((w, h)),
        Ok(Ok(_)) => Err(image_error(path, "image has zero size")),
        Ok(Err(e)) => Err(image_error(path, e)),
        Err(_) => Err(image_error(path, "decoder failed reading the header")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_bytes(w: u32, h: u32) -> Vec<u8> {
        let img = GrayImage::from_fn(w, h, |x, y| image::Luma([(x * 7 + y * 3) as u8]));
        let mut out = Vec::new();
        DynamicImage::ImageLuma8(img)
            .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
            .unwrap();
        out
    }

    #[test]
    fn loads_png_as_gray_and_rgb() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        std::fs::write(&p, png_bytes(5, 3)).unwrap();
        let g = load_gray(&p).unwrap();
        assert_eq!(g.dimensions(), (5, 3));
        assert_eq!(g.get_pixel(2, 1).0[0], 17);
        let rgb = load_rgb(&p).unwrap();
        assert_eq!(rgb.get_pixel(2, 1).0, [17, 17, 17]);
        assert_eq!(image_dimensions(&p).unwrap(), (5, 3));
    }

    #[test]
    fn truncated_and_garbage_files_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let bytes = png_bytes(40, 40);
        let trunc = dir.path().join("trunc.png");
        std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
        let e = load_gray(&trunc).unwrap_err();
        assert!(e.to_string().contains("trunc.png"), "{e}");
        let junk = dir.path().join("junk.jpg");
        std::fs::write(&junk, b"this is not an image").unwrap();
        assert!(load_rgb(&junk).unwrap_err().to_string().contains("junk.jpg"));
        assert!(image_dimensions(&junk)
            .unwrap_err()
            .to_string()
            .contains("junk.jpg"));
        let mut jpeg = Vec::new();
        DynamicImage::ImageLuma8(GrayImage::from_fn(64, 64, |x, y| {
            image::Luma([(x ^ y) as u8 * 4])
        }))
        .write_to(&mut std::io::Cursor::new(&mut jpeg), ImageFormat::Jpeg)
        .unwrap();
        let whole = dir.path().join("whole.jpg");
        std::fs::write(&whole, &jpeg).unwrap();
        assert_eq!(load_gray(&whole).unwrap().dimensions(), (64, 64));
        let cut = dir.path().join("cut.jpg");
        std::fs::write(&cut, &jpeg[..jpeg.len() * 2 / 3]).unwrap();
        let e = load_gray(&cut).unwrap_err().to_string();
        assert!(e.contains("cut.jpg") && e.contains("truncated"), "{e}");
        assert!(image_dimensions(&cut)
            .unwrap_err()
            .to_string()
            .contains("truncated"));
        assert_eq!(image_dimensions(&whole).unwrap(), (64, 64));
        // Named `.jpg` but empty or text: say what the file is (it used to read "truncated JPEG").
        let zero = dir.path().join("zero.jpg");
        std::fs::write(&zero, b"").unwrap();
        let text = dir.path().join("notes.jpg");
        std::fs::write(&text, b"version: 1\nn_points: 68\n").unwrap();
        for (p, says) in [(&zero, "empty file"), (&text, "a text file")] {
            for e in [
                load_gray(p).unwrap_err().to_string(),
                image_dimensions(p).unwrap_err().to_string(),
            ] {
                assert!(e.contains(says) && !e.contains("truncated"), "{e}");
                assert!(e.contains(p.file_name().unwrap().to_str().unwrap()), "{e}");
            }
        }
        let binary = dir.path().join("bin.jpg");
        std::fs::write(&binary, [0u8, 1, 2, 3, 250, 251]).unwrap();
        let e = image_dimensions(&binary).unwrap_err().to_string();
        assert!(e.contains("first bytes 00 01 02 03 fa fb"), "{e}");
        let empty = dir.path().join("empty.png");
        std::fs::write(&empty, b"").unwrap();
        assert!(load_gray(&empty).unwrap_err().to_string().contains("empty.png"));
        let missing = dir.path().join("missing.png");
        assert!(load_gray(&missing)
            .unwrap_err()
            .to_string()
            .contains("missing.png"));
    }
}
