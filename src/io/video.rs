//! Video input: frames from a folder of images, a `.y4m` (YUV4MPEG2) file decoded here, or any
//! other video through an `ffmpeg` executable piping y4m; and a `.y4m` writer for overlays.
//!
//! Conventions:
//! - A folder's frames are its image files ([`IMAGE_EXTENSIONS`]) sorted by name with runs of
//!   digits compared as numbers (`frame_2` < `frame_10`); subfolders and other files are ignored.
//!   A frame's gray image is exactly what [`super::image::load_gray`] gives for the same file,
//!   i.e. what a landmark model sees when the file is a dataset image.
//! - y4m: 8-bit 4:2:0 (`420jpeg`, `420paldv`, `420mpeg2`, `420`), 4:2:2, 4:4:4 (and `444alpha`,
//!   alpha dropped) and `mono`. Chroma is upsampled by replication (siting is not interpolated).
//!   Colour is BT.601, limited range unless the header says `XCOLORRANGE=FULL`. The gray image
//!   is the Y plane, stretched to full range when the stream is limited range, so a face has
//!   the same contrast as when its PNG is loaded.
//! - Frame indices are 0-based and count every frame, readable or not; frames without a file
//!   name are called `frame_%05d`.

use super::atomic::AtomicFile;
use super::image::{image_dimensions, is_image_path, load_dynamic, IMAGE_EXTENSIONS};
use crate::{Error, Result};
use image::{GrayImage, RgbImage};
use std::cmp::Ordering;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// One decoded frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// 0-based position in the video, counting unreadable frames too.
    pub index: usize,
    /// File stem for a folder frame, `frame_%05d` for a stream.
    pub name: String,
    pub image: RgbImage,
    /// The luma image the landmark models and the face detector take.
    pub gray: GrayImage,
}

/// A sequence of frames of one size; `next_frame` returns `None` at the end, and an error for
/// one frame does not end the sequence where the source can go on (a folder can, a stream
/// cannot).
pub trait FrameSource: Send {
    /// Number of frames, when known before reading them.
    fn len_hint(&self) -> Option<usize>;
    /// Frames per second, when the source says.
    fn fps(&self) -> Option<f64>;
    /// Width and height of every frame.
    fn size(&self) -> (u32, u32);
    fn next_frame(&mut self) -> Option<Result<Frame>>;
    /// One line for logs: kind, path, size, frame count.
    fn describe(&self) -> String;
}

/// Opens a folder of frames, a `.y4m` file, or another video file through `ffmpeg`.
pub fn open_video(path: &Path) -> Result<Box<dyn FrameSource>> {
    if path.is_dir() {
        return Ok(Box::new(FolderSource::open(path)?));
    }
    if !path.is_file() {
        return Err(video_error(path, "no such file or folder"));
    }
    let is_y4m = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("y4m"));
    if is_y4m {
        Ok(Box::new(Y4mSource::open_file(path)?))
    } else {
        Ok(Box::new(Y4mSource::open_ffmpeg(path)?))
    }
}

fn video_error(path: &Path, msg: impl Into<String>) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Orders names with runs of ASCII digits compared by value (`a2` < `a10`); equal values with
/// different zero padding, and otherwise equal names, fall back to plain byte order.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (x, y) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < x.len() && j < y.len() {
        if x[i].is_ascii_digit() && y[j].is_ascii_digit() {
            let si = i;
            while i < x.len() && x[i].is_ascii_digit() {
                i += 1;
            }
            let sj = j;
            while j < y.len() && y[j].is_ascii_digit() {
                j += 1;
            }
            let da = trim_zeros(&x[si..i]);
            let db = trim_zeros(&y[sj..j]);
            let by_value = da.len().cmp(&db.len()).then_with(|| da.cmp(db));
            if by_value != Ordering::Equal {
                return by_value;
            }
        } else {
            if x[i] != y[j] {
                return x[i].cmp(&y[j]);
            }
            i += 1;
            j += 1;
        }
    }
    (x.len() - i).cmp(&(y.len() - j)).then_with(|| x.cmp(y))
}

fn trim_zeros(digits: &[u8]) -> &[u8] {
    let k = digits.iter().take_while(|&&d| d == b'0').count();
    &digits[k..]
}

/// The image files directly in `dir`, in natural order of their file names.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let path = entry.path();
        if path.is_file() && is_image_path(&path) {
            files.push(path);
        }
    }
    files.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok(files)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Frames from the image files of one folder.
pub struct FolderSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    size: (u32, u32),
    next: usize,
}

impl FolderSource {
    /// Lists the folder; the frame size is that of the first image whose header reads.
    pub fn open(dir: &Path) -> Result<FolderSource> {
        let files = list_frames(dir)?;
        if files.is_empty() {
            return Err(video_error(
                dir,
                format!(
                    "no frames: the folder holds no images ({})",
                    IMAGE_EXTENSIONS.join(", ")
                ),
            ));
        }
        let size = files
            .iter()
            .find_map(|f| image_dimensions(f).ok())
            .ok_or_else(|| video_error(dir, format!("none of its {} images can be read", files.len())))?;
        Ok(FolderSource {
            dir: dir.to_path_buf(),
            files,
            size,
            next: 0,
        })
    }

    fn read(&self, index: usize) -> Result<Frame> {
        let path = &self.files[index];
        let img = load_dynamic(path)?;
        if (img.width(), img.height()) != self.size {
            return Err(Error::Image {
                path: path.clone(),
                msg: format!(
                    "frame is {}x{}, but the video's frames are {}x{}",
                    img.width(),
                    img.height(),
                    self.size.0,
                    self.size.1
                ),
            });
        }
        let gray = img.to_luma8();
        Ok(Frame {
            index,
            name: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("frame_{index:05}")),
            image: img.into_rgb8(),
            gray,
        })
    }
}

impl FrameSource for FolderSource {
    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }

    fn fps(&self) -> Option<f64> {
        None
    }

    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn next_frame(&mut self) -> Option<Result<Frame>> {
        if self.next >= self.files.len() {
            return None;
        }
        let i = self.next;
        self.next += 1;
        Some(self.read(i))
    }

    fn describe(&self) -> String {
        format!(
            "frame folder {} ({} frames, {}x{})",
            self.dir.display(),
            self.files.len(),
            self.size.0,
            self.size.1
        )
    }
}

/// How the chroma planes of a y4m stream are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Y4mChroma {
    /// 4:2:0, any siting (`420jpeg`, `420paldv`, `420mpeg2`, `420`).
    C420,
    C422,
    C444,
    /// 4:4:4 with a fourth (alpha) plane, which is skipped.
    C444Alpha,
    Mono,
}

impl Y4mChroma {
    fn parse(tag: &str) -> Option<Y4mChroma> {
        Some(match tag {
            "420jpeg" | "420paldv" | "420mpeg2" | "420" => Y4mChroma::C420,
            "422" => Y4mChroma::C422,
            "444" => Y4mChroma::C444,
            "444alpha" => Y4mChroma::C444Alpha,
            "mono" => Y4mChroma::Mono,
            _ => return None,
        })
    }

    /// Width and height of one chroma plane (0x0 for mono).
    fn plane_size(&self, w: usize, h: usize) -> (usize, usize) {
        match self {
            Y4mChroma::C420 => (w.div_ceil(2), h.div_ceil(2)),
            Y4mChroma::C422 => (w.div_ceil(2), h),
            Y4mChroma::C444 | Y4mChroma::C444Alpha => (w, h),
            Y4mChroma::Mono => (0, 0),
        }
    }

    /// Horizontal and vertical subsampling shifts.
    fn shifts(&self) -> (u32, u32) {
        match self {
            Y4mChroma::C420 => (1, 1),
            Y4mChroma::C422 => (1, 0),
            _ => (0, 0),
        }
    }
}

/// The stream header of a y4m file.
#[derive(Clone, Debug, PartialEq)]
pub struct Y4mHeader {
    pub width: u32,
    pub height: u32,
    /// Frame rate as a fraction, when given and not 0:0.
    pub fps: Option<(u32, u32)>,
    pub chroma: Y4mChroma,
    /// `XCOLORRANGE=FULL`; otherwise limited (studio) range.
    pub full_range: bool,
}

/// The longest header line accepted; a longer one means the file is not y4m.
const MAX_HEADER: usize = 4096;

impl Y4mHeader {
    /// Parses the stream header line (without the newline).
    pub fn parse(line: &str) -> std::result::Result<Y4mHeader, String> {
        let mut tokens = line.split(' ');
        if tokens.next() != Some("YUV4MPEG2") {
            return Err("not a YUV4MPEG2 stream (no `YUV4MPEG2` signature)".into());
        }
        let (mut width, mut height, mut fps) = (None, None, None);
        let mut chroma = Y4mChroma::C420;
        let mut full_range = false;
        for tok in tokens.filter(|t| !t.is_empty()) {
            let (tag, val) = tok.split_at(1);
            match tag {
                "W" => width = Some(parse_dim(val, "W")?),
                "H" => height = Some(parse_dim(val, "H")?),
                "F" => fps = parse_ratio(val)?,
                "C" => {
                    chroma = Y4mChroma::parse(val).ok_or_else(|| {
                        format!(
                            "colour space `C{val}` is not supported (8-bit 420jpeg, 420paldv, \
                             420mpeg2, 420, 422, 444, 444alpha and mono are)"
                        )
                    })?
                }
                "X" => {
                    if let Some(range) = val.strip_prefix("COLORRANGE=") {
                        full_range = range.eq_ignore_ascii_case("FULL");
                    }
                }
                // Interlacing (I), aspect (A) and unknown tags do not change how pixels decode.
                _ => {}
            }
        }
        let width = width.ok_or("header has no width (W)")?;
        let height = height.ok_or("header has no height (H)")?;
        Ok(Y4mHeader {
            width,
            height,
            fps,
            chroma,
            full_range,
        })
    }

    /// Bytes of one frame's planes.
    pub fn frame_bytes(&self) -> usize {
        let (w, h) = (self.width as usize, self.height as usize);
        let (cw, ch) = self.chroma.plane_size(w, h);
        let alpha = if self.chroma == Y4mChroma::C444Alpha {
            w * h
        } else {
            0
        };
        w * h + 2 * cw * ch + alpha
    }
}

fn parse_dim(val: &str, tag: &str) -> std::result::Result<u32, String> {
    match val.parse::<u32>() {
        Ok(v) if v > 0 && v <= 1 << 16 => Ok(v),
        _ => Err(format!("bad {tag} `{val}` (a size from 1 to 65536)")),
    }
}

fn parse_ratio(val: &str) -> std::result::Result<Option<(u32, u32)>, String> {
    let bad = || format!("bad frame rate F`{val}` (expected N:D)");
    let (n, d) = val.split_once(':').ok_or_else(bad)?;
    let n: u32 = n.parse().map_err(|_| bad())?;
    let d: u32 = d.parse().map_err(|_| bad())?;
    match (n, d) {
        (0, 0) => Ok(None),
        (_, 0) | (0, _) => Err(bad()),
        _ => Ok(Some((n, d))),
    }
}

/// Reads one `\n`-terminated header line of at most [`MAX_HEADER`] bytes; `Ok(None)` at a clean
/// end of stream.
fn read_line<R: BufRead>(r: &mut R) -> std::io::Result<Option<std::result::Result<String, String>>> {
    let mut line = Vec::new();
    let n = r.take(MAX_HEADER as u64 + 1).read_until(b'\n', &mut line)?;
    if n == 0 {
        return Ok(None);
    }
    if line.last() != Some(&b'\n') {
        return Ok(Some(Err(if line.len() > MAX_HEADER {
            format!("header line longer than {MAX_HEADER} bytes")
        } else {
            "stream ends inside a header line".to_string()
        })));
    }
    line.pop();
    Ok(Some(
        String::from_utf8(line).map_err(|_| "header is not ASCII text".to_string()),
    ))
}

/// Decodes a y4m byte stream frame by frame.
pub struct Y4mReader<R> {
    reader: BufReader<R>,
    header: Y4mHeader,
    /// Names the stream in errors.
    label: PathBuf,
    buf: Vec<u8>,
    index: usize,
    done: bool,
}

impl<R: Read> Y4mReader<R> {
    /// Reads the stream header; `label` is the file named in errors.
    pub fn new(inner: R, label: &Path) -> Result<Y4mReader<R>> {
        let mut reader = BufReader::with_capacity(1 << 20, inner);
        let line = read_line(&mut reader)
            .map_err(|e| Error::io(label, e))?
            .ok_or_else(|| video_error(label, "empty stream (no YUV4MPEG2 header)"))?
            .map_err(|m| video_error(label, m))?;
        let header = Y4mHeader::parse(&line).map_err(|m| video_error(label, m))?;
        Ok(Y4mReader {
            reader,
            buf: vec![0; header.frame_bytes()],
            header,
            label: label.to_path_buf(),
            index: 0,
            done: false,
        })
    }

    pub fn header(&self) -> &Y4mHeader {
        &self.header
    }

    /// The next frame's raw planes (Y, then chroma, as in the file); `None` at the end. A
    /// truncated or malformed frame ends the stream with an error naming the frame.
    pub fn next_planes(&mut self) -> Option<Result<&[u8]>> {
        if self.done {
            return None;
        }
        let index = self.index;
        let fail = |s: &mut Self, msg: String| {
            s.done = true;
            Some(Err(video_error(&s.label, format!("frame {index}: {msg}"))))
        };
        let line = match read_line(&mut self.reader) {
            Ok(None) => {
                self.done = true;
                return None;
            }
            Ok(Some(Ok(line))) => line,
            Ok(Some(Err(m))) => return fail(self, m),
            Err(e) => return fail(self, e.to_string()),
        };
        if line != "FRAME" && !line.starts_with("FRAME ") {
            let shown: String = line.chars().take(20).collect();
            return fail(self, format!("expected a FRAME header, found `{shown}`"));
        }
        let mut got = 0;
        while got < self.buf.len() {
            match self.reader.read(&mut self.buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return fail(self, e.to_string()),
            }
        }
        if got < self.buf.len() {
            let need = self.buf.len();
            return fail(self, format!("truncated: {got} of {need} bytes"));
        }
        self.index += 1;
        Some(Ok(&self.buf))
    }

    /// The next frame decoded to RGB and gray.
    pub fn next_frame(&mut self) -> Option<Result<Frame>> {
        let index = self.index;
        let header = self.header.clone();
        let planes = match self.next_planes()? {
            Ok(p) => p,
            Err(e) => return Some(Err(e)),
        };
        let (image, gray) = decode_planes(&header, planes);
        Some(Ok(Frame {
            index,
            name: format!("frame_{index:05}"),
            image,
            gray,
        }))
    }
}

/// BT.601 luma weights.
const KR: f32 = 0.299;
const KB: f32 = 0.114;
const KG: f32 = 1.0 - KR - KB;

/// Scale and offset of Y and of the colour differences for a range: value = offset + scale * x.
fn range_scales(full: bool) -> (f32, f32, f32) {
    if full {
        (255.0, 0.0, 255.0)
    } else {
        (219.0, 16.0, 224.0)
    }
}

fn to_u8(v: f32) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

/// Y'CbCr planes to RGB (BT.601) and full-range gray.
fn decode_planes(header: &Y4mHeader, planes: &[u8]) -> (RgbImage, GrayImage) {
    let (w, h) = (header.width as usize, header.height as usize);
    let (y_scale, y_off, c_scale) = range_scales(header.full_range);
    let y_plane = &planes[..w * h];
    // Y' = offset + scale * E_y, so E_y in [0, 1] maps back to 0..255 gray.
    let gray_lut: Vec<u8> = (0..256)
        .map(|v| to_u8((v as f32 - y_off) * 255.0 / y_scale))
        .collect();
    let gray = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        image::Luma([gray_lut[y_plane[y as usize * w + x as usize] as usize]])
    });
    if header.chroma == Y4mChroma::Mono {
        let rgb = RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let g = gray.get_pixel(x, y).0[0];
            image::Rgb([g, g, g])
        });
        return (rgb, gray);
    }
    let (cw, ch) = header.chroma.plane_size(w, h);
    let (sx, sy) = header.chroma.shifts();
    let u_plane = &planes[w * h..w * h + cw * ch];
    let v_plane = &planes[w * h + cw * ch..w * h + 2 * cw * ch];
    // E_b - E_y = (Cb - 128) / c_scale * 2 (1 - Kb), likewise for red.
    let cb_to_b = 2.0 * (1.0 - KB) / c_scale;
    let cr_to_r = 2.0 * (1.0 - KR) / c_scale;
    let rgb = RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let ey = (y_plane[y as usize * w + x as usize] as f32 - y_off) / y_scale;
        let c = (y >> sy) as usize * cw + (x >> sx) as usize;
        let db = (u_plane[c] as f32 - 128.0) * cb_to_b;
        let dr = (v_plane[c] as f32 - 128.0) * cr_to_r;
        let r = ey + dr;
        let b = ey + db;
        let g = (ey - KR * r - KB * b) / KG;
        image::Rgb([to_u8(255.0 * r), to_u8(255.0 * g), to_u8(255.0 * b)])
    });
    (rgb, gray)
}

/// Frames from a y4m file or from an `ffmpeg` process piping y4m.
pub struct Y4mSource {
    reader: Y4mReader<Box<dyn Read + Send>>,
    path: PathBuf,
    len_hint: Option<usize>,
    ffmpeg: Option<FfmpegChild>,
}

struct FfmpegChild {
    child: Child,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl Y4mSource {
    /// Opens a `.y4m` file.
    pub fn open_file(path: &Path) -> Result<Y4mSource> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len() as usize;
        let reader = Y4mReader::new(Box::new(file) as Box<dyn Read + Send>, path)?;
        // Exact when frame headers carry no parameters, as writers usually emit.
        let per_frame = reader.header.frame_bytes() + "FRAME\n".len();
        Ok(Y4mSource {
            len_hint: Some(file_len / per_frame),
            reader,
            path: path.to_path_buf(),
            ffmpeg: None,
        })
    }

    /// Decodes any video `ffmpeg` reads, piped as 4:2:0 y4m.
    pub fn open_ffmpeg(path: &Path) -> Result<Y4mSource> {
        let spawned = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(path)
            .args(["-f", "yuv4mpegpipe", "-pix_fmt", "yuv420p", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(video_error(path, no_ffmpeg_message(path)));
            }
            Err(e) => return Err(video_error(path, format!("cannot run ffmpeg: {e}"))),
        };
        let stdout = child.stdout.take().expect("stdout was piped");
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = s.read_to_string(&mut text);
                text
            })
        });
        let mut ffmpeg = FfmpegChild { child, stderr };
        let reader = match Y4mReader::new(Box::new(stdout) as Box<dyn Read + Send>, path) {
            Ok(r) => r,
            Err(e) => {
                let detail = ffmpeg.finish();
                return Err(match detail {
                    Some(msg) => video_error(path, format!("ffmpeg cannot decode it: {msg}")),
                    None => e,
                });
            }
        };
        Ok(Y4mSource {
            reader,
            path: path.to_path_buf(),
            len_hint: None,
            ffmpeg: Some(ffmpeg),
        })
    }

    pub fn header(&self) -> &Y4mHeader {
        self.reader.header()
    }
}

impl FfmpegChild {
    /// Waits for the process; its error text when it failed.
    fn finish(&mut self) -> Option<String> {
        let status = self.child.wait().ok();
        let text = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        match status {
            Some(s) if s.success() => None,
            Some(s) => Some(format!("ffmpeg exited with {s}: {}", text.trim())),
            None => Some("ffmpeg could not be waited for".to_string()),
        }
    }
}

impl Drop for FfmpegChild {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// What to do without ffmpeg: the exact commands that convert a video to what facecap reads.
pub fn no_ffmpeg_message(path: &Path) -> String {
    let p = path.display();
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "video".into());
    format!(
        "not a frame folder or .y4m file, and no `ffmpeg` executable is on PATH to decode it. \
         Install ffmpeg, or convert the video elsewhere to a y4m file: \
         `ffmpeg -i {p} -f yuv4mpegpipe -pix_fmt yuv420p {stem}.y4m`, \
         or to a folder of frames: `mkdir {stem}_frames && ffmpeg -i {p} {stem}_frames/frame_%05d.png`"
    )
}

impl FrameSource for Y4mSource {
    fn len_hint(&self) -> Option<usize> {
        self.len_hint
    }

    fn fps(&self) -> Option<f64> {
        self.reader.header.fps.map(|(n, d)| n as f64 / d as f64)
    }

    fn size(&self) -> (u32, u32) {
        (self.reader.header.width, self.reader.header.height)
    }

    fn next_frame(&mut self) -> Option<Result<Frame>> {
        match self.reader.next_frame() {
            None => {
                // A clean end of the pipe can still hide a failed decode.
                let failed = self.ffmpeg.as_mut().and_then(|f| f.finish());
                self.ffmpeg = None;
                failed.map(|msg| Err(video_error(&self.path, msg)))
            }
            other => other,
        }
    }

    fn describe(&self) -> String {
        let h = &self.reader.header;
        let kind = if self.ffmpeg.is_some() {
            "video via ffmpeg"
        } else {
            "y4m"
        };
        let frames = self.len_hint.map(|n| format!(", {n} frames")).unwrap_or_default();
        let fps = self.fps().map(|f| format!(", {f:.3} fps")).unwrap_or_default();
        format!(
            "{kind} {} ({}x{}{frames}{fps})",
            self.path.display(),
            h.width,
            h.height
        )
    }
}

/// Writes RGB frames as an 8-bit limited-range BT.601 y4m file, atomically: the file appears
/// under its name only after [`Y4mWriter::finish`].
pub struct Y4mWriter {
    out: AtomicFile,
    width: u32,
    height: u32,
    chroma: Y4mChroma,
    planes: Vec<u8>,
}

impl Y4mWriter {
    /// `chroma` is [`Y4mChroma::C420`] (written as `C420jpeg`, chroma averaged over 2x2 blocks)
    /// or [`Y4mChroma::C444`]; `fps` is a fraction N/D.
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: (u32, u32),
        chroma: Y4mChroma,
    ) -> Result<Y4mWriter> {
        let tag = match chroma {
            Y4mChroma::C420 => "420jpeg",
            Y4mChroma::C444 => "444",
            other => {
                return Err(Error::invalid(
                    "y4m chroma",
                    format!("{other:?}"),
                    "the writer takes C420 or C444",
                ))
            }
        };
        parse_dim(&width.to_string(), "width").map_err(|m| Error::invalid("y4m width", width, m))?;
        parse_dim(&height.to_string(), "height").map_err(|m| Error::invalid("y4m height", height, m))?;
        if fps.0 == 0 || fps.1 == 0 {
            return Err(Error::invalid(
                "y4m fps",
                format!("{}:{}", fps.0, fps.1),
                "both parts must be > 0",
            ));
        }
        let mut out = AtomicFile::create(path)?;
        writeln!(
            out,
            "YUV4MPEG2 W{width} H{height} F{}:{} Ip A1:1 C{tag} XCOLORRANGE=LIMITED",
            fps.0, fps.1
        )
        .map_err(|e| Error::io(path, e))?;
        Ok(Y4mWriter {
            out,
            width,
            height,
            chroma,
            planes: Vec::new(),
        })
    }

    /// Appends one frame, which must have the size given at creation.
    pub fn write_frame(&mut self, image: &RgbImage) -> Result<()> {
        if image.dimensions() != (self.width, self.height) {
            return Err(video_error(
                self.out.path(),
                format!(
                    "frame is {}x{}, the video is {}x{}",
                    image.width(),
                    image.height(),
                    self.width,
                    self.height
                ),
            ));
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let (y_scale, y_off, c_scale) = range_scales(false);
        let ycc = |p: &image::Rgb<u8>| -> [f32; 3] {
            let [r, g, b] = p.0.map(|c| c as f32 / 255.0);
            let ey = KR * r + KG * g + KB * b;
            [
                y_off + y_scale * ey,
                128.0 + c_scale * (b - ey) / (2.0 * (1.0 - KB)),
                128.0 + c_scale * (r - ey) / (2.0 * (1.0 - KR)),
            ]
        };
        let (cw, ch) = self.chroma.plane_size(w, h);
        let (sx, sy) = self.chroma.shifts();
        self.planes.clear();
        self.planes.resize(w * h + 2 * cw * ch, 0);
        let mut sums = vec![[0f32; 3]; cw * ch];
        for (x, y, p) in image.enumerate_pixels() {
            let v = ycc(p);
            self.planes[y as usize * w + x as usize] = to_u8(v[0]);
            let c = &mut sums[(y >> sy) as usize * cw + (x >> sx) as usize];
            c[0] += v[1];
            c[1] += v[2];
            c[2] += 1.0;
        }
        let (u, v) = self.planes[w * h..].split_at_mut(cw * ch);
        for (k, s) in sums.iter().enumerate() {
            u[k] = to_u8(s[0] / s[2]);
            v[k] = to_u8(s[1] / s[2]);
        }
        let path = self.out.path().to_path_buf();
        self.out.write_all(b"FRAME\n").map_err(|e| Error::io(&path, e))?;
        self.out.write_all(&self.planes).map_err(|e| Error::io(&path, e))
    }

    /// Completes the file under its final name.
    pub fn finish(self) -> Result<()> {
        self.out.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_digit_runs_by_value() {
        let mut names = vec![
            "frame_10.png",
            "frame_2.png",
            "frame_1.png",
            "Frame_3.png",
            "frame_02.png",
            "a.png",
        ];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            names,
            [
                "Frame_3.png",
                "a.png",
                "frame_1.png",
                "frame_02.png",
                "frame_2.png",
                "frame_10.png"
            ]
        );
        assert_eq!(natural_cmp("x9y", "x10y"), Ordering::Less);
        assert_eq!(natural_cmp("x10", "x10a"), Ordering::Less);
        assert_eq!(natural_cmp("img_00999", "img_01000"), Ordering::Less);
        assert_eq!(natural_cmp("same", "same"), Ordering::Equal);
    }

    #[test]
    fn header_parses_tags_and_rejects_bad_ones() {
        let h =
            Y4mHeader::parse("YUV4MPEG2 W640 H360 F30000:1001 Ip A1:1 C420mpeg2 XYSCSS=420MPEG2").unwrap();
        assert_eq!(
            (h.width, h.height, h.fps, h.chroma, h.full_range),
            (640, 360, Some((30000, 1001)), Y4mChroma::C420, false)
        );
        assert_eq!(h.frame_bytes(), 640 * 360 * 3 / 2);
        let h = Y4mHeader::parse("YUV4MPEG2 H3 W5 C422 XCOLORRANGE=FULL F0:0").unwrap();
        assert_eq!(
            (h.width, h.height, h.fps, h.chroma, h.full_range),
            (5, 3, None, Y4mChroma::C422, true)
        );
        assert_eq!(h.frame_bytes(), 15 + 2 * 3 * 3);
        assert_eq!(
            Y4mHeader::parse("YUV4MPEG2 W5 H3").unwrap().frame_bytes(),
            15 + 2 * 3 * 2
        );
        assert_eq!(
            Y4mHeader::parse("YUV4MPEG2 W4 H2 Cmono").unwrap().frame_bytes(),
            8
        );
        assert_eq!(
            Y4mHeader::parse("YUV4MPEG2 W4 H2 C444alpha")
                .unwrap()
                .frame_bytes(),
            32
        );
        for (bad, needle) in [
            ("YUV4MPEG W4 H2", "signature"),
            ("YUV4MPEG2 H2", "width"),
            ("YUV4MPEG2 W4", "height"),
            ("YUV4MPEG2 W0 H2", "bad W"),
            ("YUV4MPEG2 W4 Hx", "bad H"),
            ("YUV4MPEG2 W4 H2 F30:0", "frame rate"),
            ("YUV4MPEG2 W4 H2 F30", "frame rate"),
            ("YUV4MPEG2 W4 H2 C420p10", "C420p10"),
        ] {
            let e = Y4mHeader::parse(bad).unwrap_err();
            assert!(e.contains(needle), "{bad}: {e}");
        }
    }

    #[test]
    fn limited_range_primaries_decode_to_bt601_values() {
        // BT.601 limited-range codes of pure red, green, blue, white and black (ITU-R BT.601
        // Table 3 values, rounded): Y, Cb, Cr.
        let codes = [
            ([81u8, 90, 240], [255u8, 0, 0]),
            ([145, 54, 34], [0, 255, 0]),
            ([41, 240, 110], [0, 0, 255]),
            ([235, 128, 128], [255, 255, 255]),
            ([16, 128, 128], [0, 0, 0]),
        ];
        let header = Y4mHeader::parse("YUV4MPEG2 W1 H1 C444").unwrap();
        for (ycc, rgb) in codes {
            let (img, gray) = decode_planes(&header, &ycc);
            let got = img.get_pixel(0, 0).0;
            for (g, want) in got.iter().zip(rgb) {
                assert!((*g as i32 - want as i32).abs() <= 2, "{ycc:?} -> {got:?}");
            }
            let luma = 0.299 * rgb[0] as f32 + 0.587 * rgb[1] as f32 + 0.114 * rgb[2] as f32;
            assert!((gray.get_pixel(0, 0).0[0] as f32 - luma).abs() <= 1.5);
        }
    }
}
