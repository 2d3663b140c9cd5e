//! One module per `gpo` subcommand.

/// `println!` that returns the I/O error instead of panicking when stdout is
/// closed (`gpo tasks | head`); `main` treats a broken pipe as a normal end.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)?
    }};
}

/// `values` as `a, b, c`, each with `fmt` (`|x| format!("{x:.6}")`): how
/// the command line prints a vector of bounds.
pub(crate) fn list(values: &[f64], fmt: impl Fn(f64) -> String) -> String {
    values
        .iter()
        .map(|&x| fmt(x))
        .collect::<Vec<_>>()
        .join(", ")
}

pub mod config;
pub mod export;
pub mod import;
pub mod interrupt;
pub mod pipeline;
pub mod report;
pub mod rollout;
pub mod sweep;
pub mod train;
pub mod verify;
