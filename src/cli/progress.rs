//! Progress bars on stderr (indicatif), in one style for every long-running command.
//!
//! Drawn only when stderr is a terminal, so logs and pipes stay clean.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` units on stderr, showing position, rate-based ETA and a message.
pub fn bar(len: u64, prefix: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    let style = ProgressStyle::with_template(
        "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} (eta {eta}) {msg}",
    )
    .expect("the template is valid");
    bar.set_style(style);
    bar.set_prefix(prefix.to_string());
    bar
}
