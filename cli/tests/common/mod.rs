//! Helpers shared by the command-line tests.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `bin` with `args` in `cwd` and insists that it succeeds, printing its stderr if not.
pub fn run_ok(bin: &str, args: &[&str], cwd: &Path) -> Output {
    let out = Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs");
    assert!(
        out.status.success(),
        "{bin} {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `bin` with `args` in `cwd`: whether it succeeded, and its stderr.
pub fn run(bin: &str, args: &[&str], cwd: &Path) -> (bool, String) {
    let out = Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `per_image.csv` of a `faceeval ced` report as method -> [(image key, error)].
pub fn errors_by_method(report: &Path) -> BTreeMap<String, Vec<(String, f64)>> {
    let csv = std::fs::read_to_string(report.join("per_image.csv")).unwrap();
    let mut by_method: BTreeMap<String, Vec<(String, f64)>> = BTreeMap::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        by_method
            .entry(f[1].to_string())
            .or_default()
            .push((f[0].to_string(), f[2].parse().unwrap()));
    }
    by_method
}
