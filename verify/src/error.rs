//! The one error type of `gpo-verify`: each module's error is a variant, so callers `?` everything into [`VerifyError`].

use crate::bounds::lp::LpError;
use crate::bounds::spec::SpecError;
use crate::bounds::vnnlib::VnnlibError;
use crate::firmware::FirmwareError;
use crate::log::container::ScanError;
use crate::log::step::DecodeError;
use crate::log::LogError;
use crate::replay::ReplayError;

/// Every error `gpo-verify` returns. Each variant's message names the file,
/// the field (or record, line, property) and the value that explain it.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// A log could not be read or written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The MCAP container is damaged (offset and record named).
    #[error(transparent)]
    Scan(#[from] ScanError),
    /// A message body does not decode.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// A replay could not run.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// A spec file is unusable.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A VNNLIB file is unusable.
    #[error(transparent)]
    Vnnlib(#[from] VnnlibError),
    /// An LP gave no bound (the solver's typed status).
    #[error(transparent)]
    Lp(#[from] LpError),
    /// Building or running firmware failed.
    #[error(transparent)]
    Firmware(#[from] FirmwareError),
    /// A model is invalid or could not be loaded.
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
    /// A property cannot be posed on its model.
    #[error(transparent)]
    Property(#[from] crate::bounds::PropertyError),
    /// A name is not one of those known here (a method, a field, a setting).
    #[error(transparent)]
    Name(#[from] UnknownName),
}

/// A name that is not one of the known ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{name:?} is not {kind} ({})", known.join(", "))]
pub struct UnknownName {
    /// What the name should have been, e.g. `a method`.
    pub kind: &'static str,
    /// The name given.
    pub name: String,
    /// The names that are known.
    pub known: Vec<&'static str>,
}

impl UnknownName {
    /// `name` is not one of `known` (`kind` says what they are).
    pub fn new(kind: &'static str, name: &str, known: &[&'static str]) -> Self {
        UnknownName {
            kind,
            name: name.to_owned(),
            known: known.to_vec(),
        }
    }
}

impl From<gpo_export::ModelError> for VerifyError {
    fn from(e: gpo_export::ModelError) -> Self {
        VerifyError::Export(e.into())
    }
}

/// Result with [`VerifyError`].
pub type Result<T, E = VerifyError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::bounds::lp::SolverStatus;
    use crate::bounds::Options;

    #[test]
    fn module_errors_convert_and_keep_their_numbers() {
        fn select() -> Result<Options> {
            Ok(Options::default().select(&["crown".into(), "simplex".into()])?)
        }
        let e = select().unwrap_err();
        assert!(
            matches!(&e, VerifyError::Name(n) if n.name == "simplex"),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .contains("\"simplex\" is not a method (ibp, crown"),
            "{e}"
        );

        let e = VerifyError::from(LpError::Status(SolverStatus::MaxIterations));
        assert_eq!(e.to_string(), "clarabel status MaxIterations");
        let e = VerifyError::from(DecodeError::Truncated { field: "reward" });
        assert_eq!(e.to_string(), "body ends inside reward");
    }
}
