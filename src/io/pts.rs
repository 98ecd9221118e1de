//! iBUG `.pts` landmark files (300-W): `version: 1`, `n_points: N`, `{`, `N` lines of `x y`, `}`.
//!
//! On disk coordinates are 1-based (the centre of the top-left pixel is (1, 1)); in memory they
//! are 0-based. The shift is done exactly on the decimal text (see `decimal`), so reading a file
//! gives the correctly rounded `x_file - 1`, and `read(write(s)) == s` bit for bit.
//! The reader tolerates CRLF, blank lines, surrounding whitespace and a missing trailing newline.
//! It refuses what no annotation can be: more points than the file has room for, and coordinates
//! beyond [`MAX_COORDINATE`] (where they stop being pixel positions); whether a point lies too far
//! outside its image is the dataset's check, which knows the image size.

use super::atomic::write_atomic;
use super::decimal::{format_plus_one, parse_minus_one};
use crate::{Error, Result, Shape};
use std::path::Path;

/// The largest coordinate magnitude a `.pts` file may hold: 2^24, where an f32 stops resolving
/// whole pixels, so a larger value is a corrupt file, not an annotation.
pub const MAX_COORDINATE: f32 = 16_777_216.0;

/// The fewest bytes a point takes on disk (`1 1` and a line end), which bounds `n_points` by
/// the file's size before anything is allocated from it.
const MIN_POINT_BYTES: usize = 4;

/// Reads a `.pts` file into a 0-based shape.
pub fn read_pts(path: impl AsRef<Path>) -> Result<Shape> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_pts(&text, path)
}

/// Parses `.pts` text; `path` only names the source in errors (line numbers are 1-based).
pub fn parse_pts(text: &str, path: &Path) -> Result<Shape> {
    let err = |line: usize, msg: String| Error::parse(path, line, msg);
    // Lines with content, numbered from 1 as an editor shows them.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());

    // The declared count and its line.
    let mut header_n: Option<(usize, usize)> = None;
    let mut last_line = 0;
    let mut opened = false;
    for (no, line) in lines.by_ref() {
        last_line = no;
        if line == "{" {
            opened = true;
            break;
        }
        let Some((key, value)) = line.split_once(':') else {
            return Err(err(
                no,
                format!("expected `key: value` header or `{{`, found `{line}`"),
            ));
        };
        let value = value.trim();
        match key.trim() {
            "version" => {
                if value != "1" {
                    return Err(err(no, format!("unsupported version `{value}` (only 1)")));
                }
            }
            "n_points" => {
                let n = value
                    .parse::<usize>()
                    .map_err(|_| err(no, format!("n_points `{value}` is not a count")))?;
                header_n = Some((n, no));
            }
            other => return Err(err(no, format!("unknown header key `{other}`"))),
        }
    }
    if !opened {
        return Err(err(last_line.max(1), "missing `{` before the points".to_string()));
    }
    let Some((n, n_line)) = header_n else {
        return Err(err(
            last_line,
            "missing `n_points:` header before `{`".to_string(),
        ));
    };
    // A count the file has no room for is refused without allocating for it; the points are
    // still read first, so a bad token is reported at its own line.
    let room = text.len() / MIN_POINT_BYTES;
    let cannot_fit = || {
        err(
            n_line,
            format!(
                "n_points {n} cannot fit in a file of {} bytes (at most {room} points)",
                text.len()
            ),
        )
    };

    let mut coords = Vec::with_capacity(2 * n.min(room));
    let mut closed = false;
    for (no, line) in lines.by_ref() {
        last_line = no;
        if line == "}" {
            closed = true;
            break;
        }
        let mut fields = line.split_whitespace();
        let (Some(xs), Some(ys), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(err(no, format!("expected two numbers `x y`, found `{line}`")));
        };
        if coords.len() / 2 == n {
            return Err(err(no, format!("more points than n_points = {n}")));
        }
        for s in [xs, ys] {
            let v = parse_minus_one(s).ok_or_else(|| err(no, format!("`{s}` is not a finite number")))?;
            if v.abs() > MAX_COORDINATE {
                return Err(err(
                    no,
                    format!("coordinate `{s}` is beyond +-{MAX_COORDINATE} pixels (a corrupt file?)"),
                ));
            }
            coords.push(v);
        }
    }
    if !closed {
        return Err(err(last_line, "missing closing `}`".to_string()));
    }
    if n > room {
        return Err(cannot_fit());
    }
    if coords.len() != 2 * n {
        return Err(err(
            last_line,
            format!("n_points = {n} but {} points listed", coords.len() / 2),
        ));
    }
    if let Some((no, line)) = lines.next() {
        return Err(err(no, format!("unexpected content after `}}`: `{line}`")));
    }
    Shape::from_flat(coords).ok_or_else(|| err(last_line, "odd coordinate count".to_string()))
}

/// Formats a 0-based shape as `.pts` text (1-based, shortest exact decimals, `\n` line ends).
/// Errors when a coordinate is NaN, infinite or beyond [`MAX_COORDINATE`].
pub fn format_pts(shape: &Shape) -> Result<String> {
    let mut s = format!("version: 1\nn_points: {}\n{{\n", shape.len());
    for (i, p) in shape.points().enumerate() {
        let x = format_plus_one(p[0]);
        let y = format_plus_one(p[1]);
        let (Some(x), Some(y)) = (x, y) else {
            return Err(Error::invalid(
                "shape point",
                i,
                format!("non-finite coordinate {p:?}"),
            ));
        };
        if p[0].abs() > MAX_COORDINATE || p[1].abs() > MAX_COORDINATE {
            // Never write what the reader refuses.
            return Err(Error::invalid(
                "shape point",
                i,
                format!("coordinate {p:?} is beyond +-{MAX_COORDINATE} pixels"),
            ));
        }
        s.push_str(&x);
        s.push(' ');
        s.push_str(&y);
        s.push('\n');
    }
    s.push_str("}\n");
    Ok(s)
}

/// Writes a 0-based shape as a `.pts` file, atomically.
pub fn write_pts(path: impl AsRef<Path>, shape: &Shape) -> Result<()> {
    let text = format_pts(shape)?;
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Shape> {
        parse_pts(text, Path::new("t.pts"))
    }

    #[test]
    fn converts_one_based_to_zero_based() {
        let s = parse("version: 1\nn_points: 2\n{\n1 1\n10.5 20.25\n}\n").unwrap();
        assert_eq!(s.point(0), [0.0, 0.0]);
        assert_eq!(s.point(1), [9.5, 19.25]);
        let text = format_pts(&s).unwrap();
        assert_eq!(text, "version: 1\nn_points: 2\n{\n1 1\n10.5 20.25\n}\n");
    }

    #[test]
    fn huge_n_points_is_an_error_bounded_by_the_file_size_not_an_abort() {
        // Used to abort (`memory allocation of 799999999999992 bytes failed`) or panic
        // (`capacity overflow`) before any point was read.
        for n in ["99999999999999", "4611686018427387904", "18446744073709551615"] {
            let text = format!("version: 1\nn_points: {n}\n{{\n1 1\n}}\n");
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains("cannot fit") && e.contains("t.pts:2"), "{e}");
        }
        let e = parse("version: 1\nn_points: 99999999999999999999\n{\n}\n").unwrap_err();
        assert!(e.to_string().contains("not a count"), "{e}");
        // The bound is tight enough to keep real files: 68 points of `1 1` lines.
        let mut text = String::from("n_points: 68\n{\n");
        text.push_str(&"1 1\n".repeat(68));
        text.push_str("}\n");
        assert_eq!(parse(&text).unwrap().len(), 68);
    }

    #[test]
    fn absurd_coordinates_are_refused_with_the_line() {
        // 1e30 used to be read and scored (NME 4e28 %).
        let e = parse("version: 1\nn_points: 2\n{\n1 1\n1e30 5\n}\n").unwrap_err();
        assert!(
            e.to_string().contains("t.pts:5") && e.to_string().contains("1e30"),
            "{e}"
        );
        for bad in ["inf", "NaN", "-1e8"] {
            let text = format!("n_points: 1\n{{\n{bad} 1\n}}\n");
            assert!(parse(&text).is_err(), "{bad}");
        }
        assert!(format_pts(&Shape::from_flat(vec![0.0, 3.0e38]).unwrap()).is_err());
        // Points partly outside a frame (negative, large but plausible) stay valid.
        let s = parse("n_points: 2\n{\n-250.5 3\n9000 12000\n}\n").unwrap();
        assert_eq!(s.point(0), [-251.5, 2.0]);
    }

    #[test]
    fn line_numbers_count_blank_lines() {
        let e = parse("version: 1\n\nn_points: 2\n{\n1 1\n\nx 2\n}\n").unwrap_err();
        match e {
            Error::Parse { line, .. } => assert_eq!(line, 7),
            other => panic!("{other}"),
        }
    }
}
