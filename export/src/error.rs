//! Typed errors of `gpo-export`: every message names the file, the field and the value.
//!
//! [`ExportError`] is the crate's one error type; [`ModelError`] (an
//! in-memory model, no file) and [`ImportError`](crate::onnx::ImportError)
//! are its variants' payloads, returned as they are by the functions that
//! can fail only that way, and `?` converts both into it.

use std::path::PathBuf;

/// A problem with a model or network description, independent of any file.
///
/// `field` is a path into the JSON document, e.g. `layers[2].weight[3][5]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A weight, bias, limit or statistic is NaN or infinite.
    #[error("{field} is {value}, but every value must be finite")]
    NonFinite {
        /// Path of the offending value.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A length does not match what the layer before (or the head) requires.
    #[error("{field} has length {got}, expected {expected}")]
    DimMismatch {
        /// Path of the offending array.
        field: String,
        /// Length required.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// A value is finite but outside its allowed range.
    #[error("{field} is {value}: {reason}")]
    InvalidValue {
        /// Path of the offending value.
        field: String,
        /// The value found, printed.
        value: String,
        /// What was expected instead.
        reason: String,
    },
    /// The model uses something this exporter cannot express.
    #[error("{field}: {reason}")]
    Unsupported {
        /// Path of the offending part.
        field: String,
        /// Why it cannot be exported.
        reason: String,
    },
}

/// Errors of `gpo-export`.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The JSON is malformed, truncated, or a field has the wrong type.
    #[error("{}: field `{field}`: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Path of the field where parsing stopped (`.` for the document).
        field: String,
        /// serde's description, with line and column.
        message: String,
    },
    /// The document is not the kind of file expected here.
    #[error("{}: field `format` is {got:?}, expected {expected:?}", path.display())]
    WrongFormat {
        /// The file.
        path: PathBuf,
        /// Format required.
        expected: &'static str,
        /// Format found.
        got: String,
    },
    /// The document's version is not one this build reads.
    #[error("{}: {format} version {version} is not supported (this build reads version {supported}); {}", path.display(), version_advice(*version, *supported))]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// The document format.
        format: String,
        /// Version found.
        version: u64,
        /// The version this build reads.
        supported: u64,
    },
    /// A layer's `type` is not one of the known layers.
    #[error("{}: field `{field}` is {name:?}, not a known layer (known: {known})", path.display())]
    UnknownLayer {
        /// The file.
        path: PathBuf,
        /// Path of the `type` field.
        field: String,
        /// The unknown name.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The document parsed but describes an invalid model.
    #[error("{}: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: ModelError,
    },
    /// An in-memory model is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// An ONNX or `.nnet` file could not be imported (the node, tensor or line named).
    #[error(transparent)]
    Import(#[from] crate::onnx::ImportError),
    /// The output directory exists and overwriting was not asked for.
    #[error("{}: already exists; pass --force to replace it", path.display())]
    OutputExists {
        /// The directory.
        path: PathBuf,
    },
    /// The requested crate name is not a valid Cargo package name.
    #[error("crate name {name:?} is invalid: use lowercase ASCII letters, digits, `-` and `_`, starting with a letter")]
    CrateName {
        /// The name given.
        name: String,
    },
}

/// Result with [`ExportError`].
pub type Result<T, E = ExportError> = std::result::Result<T, E>;

impl ExportError {
    /// Attaches `path` to an in-memory model error.
    pub fn invalid(path: impl Into<PathBuf>, source: ModelError) -> Self {
        ExportError::Invalid {
            path: path.into(),
            source,
        }
    }
}

/// What to do about a document of another version.
fn version_advice(version: u64, supported: u64) -> &'static str {
    if version > supported {
        "it was written by a newer gpo: update this one (`git pull && cargo build --release`, or install the newer release) to read it"
    } else {
        "it was written by an older gpo: re-train, or re-export, with this version (or read it with the gpo that wrote it)"
    }
}
