//! The one CSV writer: every CSV facecap writes goes through the `csv` crate, so a field holding
//! a comma, quote or line break (a dataset path with a comma, a method named `SDM, v1`) stays one
//! quoted field (RFC 4180) instead of shifting the columns.

use super::atomic::write_atomic_bytes;
use crate::Result;
use std::path::Path;

/// Rows (the first one usually the header) as CSV text, `\n` line ends, quoting only where needed.
pub fn csv_text<R, I, S>(rows: R) -> String
where
    R: IntoIterator<Item = I>,
    I: IntoIterator<Item = S>,
    S: AsRef<[u8]>,
{
    let mut w = csv::WriterBuilder::new()
        .flexible(true)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    for r in rows {
        // A writer into memory has no I/O to fail, and a flexible one no record length to refuse.
        let _ = w.write_record(r);
    }
    let _ = w.flush();
    String::from_utf8_lossy(w.get_ref()).into_owned()
}

/// Writes rows as a CSV file, atomically.
pub fn write_csv<R, I, S>(path: impl AsRef<Path>, rows: R) -> Result<()>
where
    R: IntoIterator<Item = I>,
    I: IntoIterator<Item = S>,
    S: AsRef<[u8]>,
{
    write_atomic_bytes(path, csv_text(rows).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_with_commas_quotes_and_line_breaks_survive_a_round_trip() {
        let rows = vec![
            vec!["image".to_string(), "note".to_string()],
            vec!["data, v2/a.png".to_string(), "say \"hi\"\nthen".to_string()],
            vec!["plain".to_string(), String::new()],
        ];
        let text = csv_text(&rows);
        assert!(text.starts_with("image,note\n\"data, v2/a.png\",\"say \"\"hi\"\"\nthen\"\n"));
        let mut r = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(text.as_bytes());
        let back: Vec<Vec<String>> = r
            .records()
            .map(|rec| rec.unwrap().iter().map(str::to_string).collect())
            .collect();
        assert_eq!(back, rows);
    }
}
