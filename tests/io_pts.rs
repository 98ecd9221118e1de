//! `.pts` reading and writing: exact round trips, tolerance of real-world formatting, and an
//! error with the right line for every malformed case.

use facecap::io::{format_pts, parse_pts, read_pts, write_pts};
use facecap::{Error, Shape};
use rand::{Rng, SeedableRng};
use std::path::Path;

fn parse(text: &str) -> facecap::Result<Shape> {
    parse_pts(text, Path::new("face.pts"))
}

fn error_line(text: &str) -> (usize, String) {
    match parse(text) {
        Err(Error::Parse { line, msg, path }) => {
            assert_eq!(path, Path::new("face.pts"));
            (line, msg)
        }
        Err(other) => panic!("expected a parse error, got {other}"),
        Ok(s) => panic!("expected a parse error, got {} points", s.len()),
    }
}

#[test]
fn random_shapes_round_trip_bit_for_bit() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.pts");
    for trial in 0..200 {
        let n = rng.gen_range(1..80);
        let coords: Vec<f32> = (0..2 * n)
            .map(|_| match rng.gen_range(0..4) {
                0 => rng.gen_range(-1000.0f32..1000.0),
                1 => f32::from_bits(rng.gen::<u32>() & 0x3fff_ffff), // tiny to ~2
                2 => rng.gen_range(-2.0f32..2.0) * 1e-7,
                _ => rng.gen_range(0..4000) as f32 * 0.25 - 1.0,
            })
            .collect();
        let shape = Shape::from_flat(coords).unwrap();
        write_pts(&path, &shape).unwrap();
        let back = read_pts(&path).unwrap();
        for (a, b) in shape.as_flat().iter().zip(back.as_flat()) {
            assert_eq!(a.to_bits(), b.to_bits(), "trial {trial}: {a} read back as {b}");
        }
    }
}

#[test]
fn awkward_floats_round_trip() {
    let awkward = [
        0.1f32,
        -0.99999994,
        -1.0,
        -1.0000001,
        f32::MIN_POSITIVE,
        1.0e-45,
        -1.0e-45,
        16777216.0,
        0.3,
        1.0 / 3.0,
        12345.678,
        -0.0,
        // The largest magnitude a .pts may hold (facecap::io::pts::MAX_COORDINATE); 3e38 used to
        // be here, and is now refused as no pixel position.
        16777215.0,
    ];
    let shape = Shape::from_flat(awkward.iter().flat_map(|&v| [v, -v]).collect()).unwrap();
    let text = format_pts(&shape).unwrap();
    let back = parse(&text).unwrap();
    for (a, b) in shape.as_flat().iter().zip(back.as_flat()) {
        // -0.0 + 1 - 1 is +0.0: equal as numbers, which is all a coordinate means.
        assert!(a == b, "{a} read back as {b}");
    }
}

#[test]
fn one_based_file_becomes_zero_based_exactly() {
    let s = parse("version: 1\nn_points: 3\n{\n1 1\n99.057 112.889\n0.5 -2\n}").unwrap();
    assert_eq!(s.point(0), [0.0, 0.0]);
    assert_eq!(s.point(1), [98.057, 111.889]);
    assert_eq!(s.point(2), [-0.5, -3.0]);
}

#[test]
fn tolerates_crlf_blank_lines_and_extra_spaces() {
    let tidy = "version: 1\nn_points: 2\n{\n10 20\n30.5 40.25\n}\n";
    let messy =
        "\r\n  version:   1 \r\nn_points:    2\r\n\r\n{\r\n  10    20  \r\n\t30.5 40.25\r\n\r\n}\r\n\r\n";
    let no_newline = "version: 1\nn_points: 2\n{\n10 20\n30.5 40.25\n}";
    let a = parse(tidy).unwrap();
    assert_eq!(parse(messy).unwrap(), a);
    assert_eq!(parse(no_newline).unwrap(), a);
    assert_eq!(a.point(1), [29.5, 39.25]);
}

#[test]
fn malformed_files_name_the_right_line() {
    let cases: [(&str, usize, &str); 9] = [
        ("version: 1\nn_points: 3\n{\n1 2\n3 4\n}\n", 6, "n_points = 3"),
        ("version: 1\nn_points: 1\n{\n1 2\n3 4\n}\n", 5, "more points"),
        ("version: 1\nn_points: 2\n{\n1 2\n3 abc\n}\n", 5, "abc"),
        ("version: 1\nn_points: 2\n{\n1 2\nNaN 4\n}\n", 5, "NaN"),
        ("version: 1\nn_points: 2\n{\n1 2\n3 4\n", 5, "closing"),
        ("version: 1\nn_points: 2\n1 2\n3 4\n}\n", 3, "header"),
        ("version: 1\n{\n1 2\n}\n", 2, "n_points"),
        ("version: 1\nn_points: two\n{\n1 2\n}\n", 2, "two"),
        ("version: 1\nn_points: 1\n{\n1 2 3\n}\n", 4, "two numbers"),
    ];
    for (text, line, needle) in cases {
        let (got, msg) = error_line(text);
        assert_eq!(got, line, "{text:?}: {msg}");
        assert!(msg.contains(needle), "{text:?}: `{msg}` lacks `{needle}`");
    }
    // With CRLF and a leading blank line the numbers are unchanged editor lines.
    let (line, _) = error_line("\r\nversion: 1\r\nn_points: 1\r\n{\r\ninf 2\r\n}\r\n");
    assert_eq!(line, 5);
    let (line, msg) = error_line("");
    assert_eq!(line, 1);
    assert!(msg.contains('{'), "{msg}");
}

#[test]
fn read_error_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.pts");
    std::fs::write(&p, "version: 1\nn_points: 1\n{\n1 x\n}\n").unwrap();
    let e = read_pts(&p).unwrap_err().to_string();
    assert!(e.contains("bad.pts:4:"), "{e}");
    let missing = read_pts(dir.path().join("none.pts")).unwrap_err().to_string();
    assert!(missing.contains("none.pts"), "{missing}");
}

#[test]
fn non_finite_shapes_are_refused_on_write() {
    let s = Shape::from_points(&[[1.0, f32::NAN]]);
    assert!(format_pts(&s).is_err());
}
