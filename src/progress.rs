//! The one place progress bars are made, so every long loop can be hidden with `--quiet`.
//!
//! On a terminal a bar is drawn in place; when standard error is a pipe or a log file, the same
//! bar prints one plain line every [`LOG_INTERVAL`] instead (`evaluating: 120/400 (30%), eta
//! 41s`), so a piped run shows that it is alive without filling the log with redraws.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static QUIET: AtomicBool = AtomicBool::new(false);

/// How often a bar prints a line when standard error is not a terminal.
pub const LOG_INTERVAL: Duration = Duration::from_secs(10);

/// Hide every progress bar and informational print made after this call (the `--quiet` flag).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether the user asked for quiet (`--quiet`): also silences informational prints such as the
/// resolved config, not only bars.
pub fn quiet_requested() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// Whether bars are hidden: quiet, or not drawn in place because standard error is no terminal.
pub fn is_quiet() -> bool {
    quiet_requested() || !std::io::stderr().is_terminal()
}

/// A progress bar over `len` items, labelled `what`: drawn on a terminal, periodic lines
/// otherwise, nothing when quiet.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    let on_terminal = std::io::stderr().is_terminal();
    let template = if quiet_requested() {
        pb.set_draw_target(ProgressDrawTarget::hidden());
        "{msg}"
    } else if on_terminal {
        "{msg:>24} [{bar:40}] {pos}/{len} {per_sec} eta {eta}"
    } else {
        pb.set_draw_target(ProgressDrawTarget::term_like_with_hz(
            Box::new(LogLines::new(LOG_INTERVAL)),
            1,
        ));
        "{msg}: {pos}/{len} ({percent}%), eta {eta}"
    };
    let style = ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(what.to_string());
    pb
}

/// A draw target for logs: keeps the bar's latest text and writes it as one line to standard
/// error at most once per interval (cursor moves and clears are a terminal's business).
#[derive(Debug)]
struct LogLines {
    interval: Duration,
    state: Mutex<LogState>,
}

#[derive(Debug)]
struct LogState {
    pending: String,
    last_line: String,
    last_at: Instant,
}

impl LogLines {
    fn new(interval: Duration) -> Self {
        LogLines {
            interval,
            state: Mutex::new(LogState {
                pending: String::new(),
                last_line: String::new(),
                last_at: Instant::now(),
            }),
        }
    }

    fn with_state(&self, f: impl FnOnce(&mut LogState)) {
        if let Ok(mut s) = self.state.lock() {
            f(&mut s);
        }
    }

    /// The line to print now, if one is due: returned rather than printed, so it is testable.
    fn due_line(&self, now: Instant) -> Option<String> {
        let mut out = None;
        let interval = self.interval;
        self.with_state(|s| {
            let line = s.pending.trim().to_string();
            s.pending.clear();
            if !line.is_empty() && line != s.last_line && now.duration_since(s.last_at) >= interval {
                s.last_line = line.clone();
                s.last_at = now;
                out = Some(line);
            }
        });
        out
    }
}

impl TermLike for LogLines {
    fn width(&self) -> u16 {
        120
    }

    fn move_cursor_up(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_down(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_right(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn move_cursor_left(&self, _n: usize) -> std::io::Result<()> {
        Ok(())
    }

    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.write_str(s)
    }

    fn write_str(&self, s: &str) -> std::io::Result<()> {
        self.with_state(|st| st.pending.push_str(s));
        Ok(())
    }

    fn clear_line(&self) -> std::io::Result<()> {
        Ok(())
    }

    fn flush(&self) -> std::io::Result<()> {
        if let Some(line) = self.due_line(Instant::now()) {
            let mut err = std::io::stderr().lock();
            writeln!(err, "{line}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_lines_print_at_most_once_per_interval_and_skip_repeats() {
        let log = LogLines::new(Duration::from_secs(10));
        let t0 = log.state.lock().unwrap().last_at;
        log.write_str("eval: 1/9").unwrap();
        assert_eq!(log.due_line(t0 + Duration::from_secs(3)), None);
        log.write_str("eval: 2/9").unwrap();
        assert_eq!(
            log.due_line(t0 + Duration::from_secs(11)).as_deref(),
            Some("eval: 2/9")
        );
        log.write_str("eval: 3/9").unwrap();
        assert_eq!(log.due_line(t0 + Duration::from_secs(15)), None);
        log.write_str("eval: 3/9").unwrap();
        assert_eq!(
            log.due_line(t0 + Duration::from_secs(22)).as_deref(),
            Some("eval: 3/9")
        );
        // The same text again is no news.
        log.write_str("eval: 3/9").unwrap();
        assert_eq!(log.due_line(t0 + Duration::from_secs(40)), None);
    }
}
