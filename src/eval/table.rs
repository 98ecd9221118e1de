//! The one table exporter: Markdown for people, CSV and JSON for programs. Cells keep the full
//! `f64`; Markdown rounds to each column's digits, CSV and JSON write the shortest exact form.

use super::benchmark::{Evaluation, Subset};
use serde_json::json;

#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Text(String),
    /// A number and the digits after the point Markdown shows.
    Number {
        value: f64,
        decimals: usize,
    },
    Count(usize),
}

impl Cell {
    fn markdown(&self) -> String {
        match self {
            Cell::Text(s) => s.replace('|', "\\|"),
            Cell::Number { value, .. } if value.is_nan() => "-".to_string(),
            // + 0.0 turns -0.0 into 0.0, and so does rounding's "-0.00" below.
            Cell::Number { value, decimals } => {
                let s = format!("{:.decimals$}", value + 0.0);
                if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
                    s.trim_start_matches('-').to_string()
                } else {
                    s
                }
            }
            Cell::Count(n) => n.to_string(),
        }
    }

    fn plain(&self) -> String {
        match self {
            Cell::Text(s) => s.clone(),
            Cell::Number { value, .. } if value.is_nan() => String::new(),
            Cell::Number { value, .. } => format!("{}", value + 0.0),
            Cell::Count(n) => n.to_string(),
        }
    }

    fn json(&self) -> serde_json::Value {
        match self {
            Cell::Text(s) => json!(s),
            Cell::Number { value, .. } if value.is_finite() => json!(value),
            Cell::Number { .. } => serde_json::Value::Null,
            Cell::Count(n) => json!(n),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub title: String,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Cell>>,
}

impl Table {
    pub fn new(title: impl Into<String>, columns: Vec<String>) -> Table {
        Table {
            title: title.into(),
            columns,
            rows: Vec::new(),
        }
    }

    /// Appends a row; it must have one cell per column.
    pub fn push(&mut self, row: Vec<Cell>) {
        debug_assert_eq!(row.len(), self.columns.len());
        self.rows.push(row);
    }

    /// A GitHub-flavoured Markdown table (numbers right-aligned), without the title.
    pub fn to_markdown(&self) -> String {
        let cells: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|r| r.iter().map(Cell::markdown).collect())
            .collect();
        let width: Vec<usize> = (0..self.columns.len())
            .map(|c| {
                cells
                    .iter()
                    .map(|r| r[c].chars().count())
                    .chain([self.columns[c].chars().count(), 3])
                    .max()
                    .unwrap_or(3)
            })
            .collect();
        let numeric: Vec<bool> = (0..self.columns.len())
            .map(|c| !self.rows.is_empty() && self.rows.iter().all(|r| !matches!(r[c], Cell::Text(_))))
            .collect();
        let line = |items: Vec<String>| format!("| {} |\n", items.join(" | "));
        let pad = |s: &str, w: usize, right: bool| {
            let n = w.saturating_sub(s.chars().count());
            if right {
                format!("{}{s}", " ".repeat(n))
            } else {
                format!("{s}{}", " ".repeat(n))
            }
        };
        let mut out = line(
            self.columns
                .iter()
                .enumerate()
                .map(|(c, h)| pad(h, width[c], numeric[c]))
                .collect(),
        );
        out += &line(
            (0..self.columns.len())
                .map(|c| {
                    if numeric[c] {
                        format!("{}:", "-".repeat(width[c] - 1))
                    } else {
                        "-".repeat(width[c])
                    }
                })
                .collect(),
        );
        for r in &cells {
            out += &line(
                r.iter()
                    .enumerate()
                    .map(|(c, s)| pad(s, width[c], numeric[c]))
                    .collect(),
            );
        }
        out
    }

    /// RFC 4180 CSV with a header row (through `io::csv_text`); numbers unrounded.
    pub fn to_csv(&self) -> String {
        let header = std::iter::once(self.columns.clone());
        let rows = self
            .rows
            .iter()
            .map(|r| r.iter().map(Cell::plain).collect::<Vec<_>>());
        crate::io::csv_text(header.chain(rows))
    }

    /// `{"title": .., "columns": [..], "rows": [{column: value, ..}, ..]}`; NaN and inf as null.
    pub fn to_json(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                let obj: serde_json::Map<String, serde_json::Value> = self
                    .columns
                    .iter()
                    .cloned()
                    .zip(r.iter().map(Cell::json))
                    .collect();
                serde_json::Value::Object(obj)
            })
            .collect();
        json!({ "title": self.title, "columns": self.columns, "rows": rows })
    }
}

fn pct(value: f64) -> Cell {
    Cell::Number {
        value: 100.0 * value,
        decimals: 2,
    }
}

/// Method statistics on one subset: NME as percent, as in the thesis's Table 3.2.
pub fn subset_table(eval: &Evaluation, subset: &Subset) -> Table {
    let t = eval.spec.threshold;
    let mut table = Table::new(
        format!(
            "{} ({} images): NME (% of {}), failure = NME > {}%",
            subset.name,
            subset.indices.len(),
            eval.spec.norm.describe(),
            100.0 * t
        ),
        [
            "method",
            "mean NME (%)",
            "median NME (%)",
            "std NME (%)",
            "failure rate (%)",
            &format!("AUC@{t}"),
            "images",
            "missing",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
    );
    for m in &eval.methods {
        let s = m.stats(&subset.indices, t);
        table.push(vec![
            Cell::Text(m.name.clone()),
            pct(s.mean),
            pct(s.median),
            pct(s.std),
            pct(s.failure_rate),
            Cell::Number {
                value: s.auc,
                decimals: 4,
            },
            Cell::Count(s.n),
            Cell::Count(s.n_missing),
        ]);
    }
    table
}

/// Mean NME (%) of every method (rows) on every subset (columns).
pub fn overview_table(eval: &Evaluation) -> Table {
    let mut columns = vec!["method".to_string()];
    columns.extend(eval.subsets.iter().map(|s| s.name.clone()));
    let mut table = Table::new(format!("mean NME (% of {})", eval.spec.norm.describe()), columns);
    for m in &eval.methods {
        let mut row = vec![Cell::Text(m.name.clone())];
        row.extend(
            eval.subsets
                .iter()
                .map(|s| pct(m.stats(&s.indices, eval.spec.threshold).mean)),
        );
        table.push(row);
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new("t", vec!["method".into(), "NME (%)".into(), "n".into()]);
        t.push(vec![
            Cell::Text("SDM, v1".into()),
            Cell::Number {
                value: 5.034999,
                decimals: 2,
            },
            Cell::Count(3),
        ]);
        t.push(vec![
            Cell::Text("a|b".into()),
            Cell::Number {
                value: f64::NAN,
                decimals: 2,
            },
            Cell::Count(10),
        ]);
        t
    }

    #[test]
    fn markdown_rounds_and_aligns() {
        let md = sample().to_markdown();
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[0], "| method  | NME (%) |   n |");
        assert_eq!(lines[1], "| ------- | ------: | --: |");
        assert_eq!(lines[2], "| SDM, v1 |    5.03 |   3 |");
        assert_eq!(lines[3], "| a\\|b    |       - |  10 |");
    }

    #[test]
    fn negative_zero_and_rounded_negatives_print_as_zero() {
        let mut t = Table::new("z", vec!["a".into(), "b".into()]);
        t.push(vec![
            Cell::Number {
                value: -0.0,
                decimals: 4,
            },
            Cell::Number {
                value: -0.0001,
                decimals: 2,
            },
        ]);
        assert_eq!(t.to_markdown().lines().nth(2).unwrap(), "| 0.0000 | 0.00 |");
        assert_eq!(t.to_csv().lines().nth(1).unwrap(), "0,-0.0001");
    }

    #[test]
    fn csv_and_json_keep_full_precision() {
        let t = sample();
        assert_eq!(t.to_csv(), "method,NME (%),n\n\"SDM, v1\",5.034999,3\na|b,,10\n");
        let j = t.to_json();
        assert_eq!(j["rows"][0]["NME (%)"], 5.034999);
        assert!(j["rows"][1]["NME (%)"].is_null());
        assert_eq!(j["rows"][1]["n"], 10);
    }
}
