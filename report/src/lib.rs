//! `gpo-report`: what the command line's reports share — summary statistics of repeated runs and SVG charts.
//!
//! A leaf crate: training, verification and the CLI's reports all draw and
//! summarise through it, so neither `gpo-train` nor `gpo-verify` needs the
//! other's, and plotting is not a training concern.
//!
//! - [`stats`]: mean, sample standard deviation (n − 1), 95 % t-interval;
//! - [`plot`]: learning curves and other line charts as SVG (no fonts or
//!   system libraries needed).

pub mod plot;
pub mod stats;

use std::path::PathBuf;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The chart could not be drawn or written.
    #[error("{}: drawing the chart: {message}", path.display())]
    Plot {
        /// The SVG file.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
}

/// This crate's result.
pub type Result<T> = std::result::Result<T, ReportError>;
