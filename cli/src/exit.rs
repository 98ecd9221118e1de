//! The one way a facecap binary ends: `tool: error: ...` with its causes on standard error and
//! exit code 1, or 0 on success and when the reader of its output went away (a closed pipe, as
//! in `faceeval ... | head`, is not a failure).

use std::io::Write;
use std::process::ExitCode;

/// Maps a binary's result to its exit code, printing the error chain once.
pub fn exit(tool: &str, result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if is_closed_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "{}", error_report(tool, &e));
            ExitCode::FAILURE
        }
    }
}

/// Whether the error comes from writing to a pipe whose reader has closed it.
pub fn is_closed_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `tool: error: top` then one `  caused by: ...` line per cause, leaving out a cause whose text
/// its parent already shows (`facecap::Error::Io` prints its `std::io::Error`, which is also its
/// source).
pub fn error_report(tool: &str, e: &anyhow::Error) -> String {
    let mut out = format!("{tool}: error: {e}\n");
    let mut shown = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !shown.contains(&text) {
            out.push_str(&format!("  caused by: {text}\n"));
        }
        shown = text;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    fn missing_file() -> anyhow::Result<()> {
        facecap::io::read_pts("/no/such/dir/a.pts")?;
        Ok(())
    }

    #[test]
    fn a_cause_already_in_its_parent_is_printed_once() {
        let e = missing_file().context("reading ground truth").unwrap_err();
        let report = error_report("faceeval", &e);
        assert!(
            report.starts_with("faceeval: error: reading ground truth\n"),
            "{report}"
        );
        assert!(report.contains("caused by: /no/such/dir/a.pts: "), "{report}");
        // The OS message appears once (it used to be repeated as its own cause).
        assert_eq!(report.matches("(os error 2)").count(), 1, "{report}");
    }

    #[test]
    fn a_closed_pipe_is_success_and_other_errors_are_not() {
        let pipe: anyhow::Result<()> =
            Err(std::io::Error::from(std::io::ErrorKind::BrokenPipe)).context("writing the table");
        assert!(is_closed_pipe(pipe.as_ref().unwrap_err()));
        assert_eq!(exit("t", pipe), ExitCode::SUCCESS);
        assert_eq!(exit("t", missing_file()), ExitCode::FAILURE);
        assert_eq!(exit("t", Ok(())), ExitCode::SUCCESS);
    }
}
