//! `gpo-verify`: replay equivalence and bound certification for exported controllers (module plan).
//!
//! Planned modules, one concept each:
//!
//! - `log/{schema,writer,reader}.rs`: the `/gpo/step` MCAP channel
//!   (`jsonschema` + `json`), a reader that never panics on corrupt files.
//! - `replay.rs`: runs a log through [`gpo_export::interp::Interpreter`] or a
//!   generated crate and reports the first divergence.
//! - `bounds/{ibp,crown,lp,bab,attack}.rs`: IBP, backward linear bounds, the
//!   clarabel triangle LP with a dual-rigorous objective, branch and bound and
//!   counterexample search, all relaxing the arithmetic of `gpo-runtime`.

/// Errors of the verification crate.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// The model could not be loaded.
    #[error(transparent)]
    Export(#[from] gpo_export::ExportError),
}
