//! A report folder: `summary.md`, tables (Markdown, CSV, JSON), CED plots (PNG, SVG), per-image
//! and per-landmark errors (CSV). Every file is written atomically; the folder is created.

use super::benchmark::Evaluation;
use super::plot::CedPlot;
use super::table::{overview_table, subset_table, Table};
use crate::io::{create_dir_all, csv_text, write_atomic_bytes};
use crate::Result;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What the report says about where the numbers come from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReportContext {
    pub title: String,
    /// The dataset, as the user named it.
    pub dataset: String,
    pub split: String,
    /// `(method, source)`: a prediction folder or a model file.
    pub sources: Vec<(String, String)>,
    /// Dataset files left out by `skip_bad`, with reasons.
    pub skipped: Vec<String>,
    /// Further lines for the summary (unmatched prediction files, ...).
    pub notes: Vec<String>,
    /// More tables `(file stem, table)` (per-stage errors of a model, ...), written beside the
    /// others and shown in the summary.
    pub extra_tables: Vec<(String, Table)>,
}

/// A name safe as a file name part (`[A-Za-z0-9_-]`, others become `_`).
pub fn file_part(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn write_table(dir: &Path, stem: &str, table: &Table) -> Result<()> {
    let md = format!("## {}\n\n{}", table.title, table.to_markdown());
    write_atomic_bytes(dir.join(format!("{stem}.md")), md.as_bytes())?;
    write_atomic_bytes(dir.join(format!("{stem}.csv")), table.to_csv().as_bytes())?;
    let json = serde_json::to_string_pretty(&table.to_json()).unwrap_or_default();
    write_atomic_bytes(dir.join(format!("{stem}.json")), json.as_bytes())
}

/// One row per image and method: `image,method,nme,status` (`nme` empty when missing).
pub fn per_image_csv(eval: &Evaluation) -> String {
    let mut rows = vec![vec![
        "image".to_string(),
        "method".into(),
        "nme".into(),
        "status".into(),
    ]];
    for (i, key) in eval.keys.iter().enumerate() {
        for m in &eval.methods {
            let (nme, status) = match &m.errors[i] {
                Some(e) => (
                    format!("{}", e.nme),
                    if e.nme > eval.spec.threshold {
                        "failure"
                    } else {
                        "ok"
                    },
                ),
                None => (String::new(), "missing"),
            };
            rows.push(vec![key.clone(), m.name.clone(), nme, status.to_string()]);
        }
    }
    csv_text(rows)
}

/// Mean normalised error of each landmark on the main subset, one column per method.
pub fn per_landmark_csv(eval: &Evaluation) -> String {
    let subset = eval.main_subset();
    let means: Vec<Vec<f64>> = eval
        .methods
        .iter()
        .map(|m| m.per_landmark_mean(&subset.indices))
        .collect();
    let n = means.iter().map(Vec::len).max().unwrap_or(0);
    let header = std::iter::once("landmark".to_string()).chain(eval.methods.iter().map(|m| m.name.clone()));
    let mut rows = vec![header.collect::<Vec<_>>()];
    for k in 0..n {
        let values = means
            .iter()
            .map(|m| m.get(k).map(|v| v.to_string()).unwrap_or_default());
        rows.push(std::iter::once(k.to_string()).chain(values).collect());
    }
    csv_text(rows)
}

/// The CED of every method on one subset sampled at 0.1 % steps of the error up to `ced_max`
/// (`error,<method>...`), for plotting elsewhere; the exact steps are in `per_image.csv`.
pub fn ced_csv(eval: &Evaluation, subset: &super::benchmark::Subset) -> String {
    let n_steps = (eval.spec.ced_max * 1000.0).round().max(1.0) as usize;
    let curves: Vec<Vec<(f64, f64)>> = eval
        .methods
        .iter()
        .map(|m| m.ced(&subset.indices).sampled(eval.spec.ced_max, n_steps))
        .collect();
    let header = std::iter::once("error".to_string()).chain(eval.methods.iter().map(|m| m.name.clone()));
    let mut rows = vec![header.collect::<Vec<_>>()];
    for k in 0..=n_steps {
        let e = curves.first().map(|c| c[k].0).unwrap_or(0.0);
        rows.push(
            std::iter::once(e.to_string())
                .chain(curves.iter().map(|c| c[k].1.to_string()))
                .collect(),
        );
    }
    csv_text(rows)
}

/// How the subsets other than the main one overlap, when they do or leave images out: the 300-W
/// tags are not a partition (a face can be both `common` and `challenging`, or neither).
pub fn subset_overlap(eval: &Evaluation) -> Option<String> {
    let main = eval.main_subset();
    let tags: Vec<&super::benchmark::Subset> = eval.subsets.iter().filter(|s| s.name != main.name).collect();
    if tags.len() < 2 {
        return None;
    }
    let mut parts = vec![];
    for (i, a) in tags.iter().enumerate() {
        for b in &tags[i + 1..] {
            let both = a.indices.iter().filter(|k| b.indices.contains(k)).count();
            if both > 0 {
                parts.push(format!("{} and {} share {both}", a.name, b.name));
            }
        }
    }
    let neither = main
        .indices
        .iter()
        .filter(|k| !tags.iter().any(|t| t.indices.contains(k)))
        .count();
    if neither > 0 {
        let names: Vec<&str> = tags.iter().map(|t| t.name.as_str()).collect();
        parts.push(format!(
            "{neither} of the {} {} images are in none of {}",
            main.indices.len(),
            main.name,
            names.join(", ")
        ));
    }
    (!parts.is_empty()).then(|| format!("subsets overlap (tags, not a partition): {}", parts.join("; ")))
}

/// Writes the report into `dir` and returns the path of `summary.md`.
pub fn write_report(dir: &Path, eval: &Evaluation, ctx: &ReportContext) -> Result<PathBuf> {
    create_dir_all(dir)?;
    let main = eval.main_subset();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# {}\n",
        if ctx.title.is_empty() {
            "Landmark evaluation"
        } else {
            &ctx.title
        }
    );
    let _ = writeln!(
        md,
        "- dataset: `{}` (split: {}, {} images, scheme {})",
        ctx.dataset,
        ctx.split,
        eval.keys.len(),
        eval.scheme_name
    );
    let _ = writeln!(
        md,
        "- error: mean point-to-point distance / {}; failure: NME > {} ({}%); AUC of the CED on [0, {}], normalised to 1",
        eval.spec.norm.describe(),
        eval.spec.threshold,
        100.0 * eval.spec.threshold,
        eval.spec.threshold
    );
    let _ = writeln!(md, "- images without a prediction count as failures (error = infinity in the CED); mean / median / std are over predicted images");
    for (name, source) in &ctx.sources {
        let _ = writeln!(md, "- method `{name}`: {source}");
    }
    if let Some(line) = subset_overlap(eval) {
        let _ = writeln!(md, "- {line}");
    }
    md.push('\n');

    let overview = overview_table(eval);
    write_table(dir, "overview", &overview)?;
    let _ = writeln!(md, "## {}\n\n{}", overview.title, overview.to_markdown());

    for subset in &eval.subsets {
        let stem = format!("table_{}", file_part(&subset.name));
        let table = subset_table(eval, subset);
        write_table(dir, &stem, &table)?;
        let plot_stem = if subset.name == main.name {
            "ced".to_string()
        } else {
            format!("ced_{}", file_part(&subset.name))
        };
        CedPlot::from_evaluation(eval, subset).write(dir, &plot_stem)?;
        write_atomic_bytes(
            dir.join(format!("{plot_stem}.csv")),
            ced_csv(eval, subset).as_bytes(),
        )?;
        let _ = writeln!(
            md,
            "## {}\n\n{}\n![CED on {}]({plot_stem}.png)\n",
            table.title,
            table.to_markdown(),
            subset.name
        );
    }

    for (stem, table) in &ctx.extra_tables {
        let stem = file_part(stem);
        write_table(dir, &stem, table)?;
        let _ = writeln!(md, "## {}\n\n{}", table.title, table.to_markdown());
    }

    let all: Vec<usize> = (0..eval.keys.len()).collect();
    let mut missing_lines = String::new();
    for m in &eval.methods {
        let missing = m.missing(&all);
        if !missing.is_empty() {
            let _ = writeln!(
                missing_lines,
                "- `{}`: {} missing: {}",
                m.name,
                missing.len(),
                missing
                    .iter()
                    .map(|&i| eval.keys[i].as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let _ = writeln!(md, "## Missing predictions\n");
    if missing_lines.is_empty() {
        let _ = writeln!(md, "None: every method predicted every image.\n");
    } else {
        let _ = writeln!(md, "{missing_lines}");
    }
    if !ctx.skipped.is_empty() {
        let _ = writeln!(md, "## Dataset files skipped ({})\n", ctx.skipped.len());
        for s in &ctx.skipped {
            let _ = writeln!(md, "- {s}");
        }
        md.push('\n');
    }
    if !ctx.notes.is_empty() {
        let _ = writeln!(md, "## Notes\n");
        for n in &ctx.notes {
            let _ = writeln!(md, "- {n}");
        }
        md.push('\n');
    }
    let _ = writeln!(md, "Files: `overview.*`, `table_<subset>.{{md,csv,json}}`, `ced*.{{png,svg,csv}}`, `per_image.csv`, `per_landmark.csv` (mean error per landmark on {}).", main.name);

    write_atomic_bytes(dir.join("per_image.csv"), per_image_csv(eval).as_bytes())?;
    write_atomic_bytes(dir.join("per_landmark.csv"), per_landmark_csv(eval).as_bytes())?;
    let summary = dir.join("summary.md");
    write_atomic_bytes(&summary, md.as_bytes())?;
    Ok(summary)
}

#[cfg(test)]
mod overlap_tests {
    use super::*;
    use crate::eval::benchmark::{EvalOptions, Subset};

    fn eval_with(subsets: &[(&str, Vec<usize>)]) -> Evaluation {
        Evaluation {
            spec: EvalOptions::new().check().expect("default options"),
            keys: (0..6).map(|i| format!("img{i}")).collect(),
            methods: vec![],
            subsets: subsets
                .iter()
                .map(|(n, i)| Subset {
                    name: n.to_string(),
                    indices: i.clone(),
                })
                .collect(),
            scheme_name: "ibug68".into(),
        }
    }

    #[test]
    fn overlapping_and_untagged_subsets_are_stated() {
        // 6 faces: common {0, 1, 2}, challenging {2, 3}; face 2 is both, faces 4 and 5 neither.
        let e = eval_with(&[
            ("full", (0..6).collect()),
            ("common", vec![0, 1, 2]),
            ("challenging", vec![2, 3]),
        ]);
        assert_eq!(
            subset_overlap(&e).as_deref(),
            Some(
                "subsets overlap (tags, not a partition): common and challenging share 1; \
                 2 of the 6 full images are in none of common, challenging"
            )
        );
        // A partition says nothing.
        let e = eval_with(&[("full", (0..4).collect()), ("a", vec![0, 1]), ("b", vec![2, 3])]);
        assert_eq!(subset_overlap(&e), None);
    }
}
