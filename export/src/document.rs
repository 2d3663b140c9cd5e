//! Reading and writing the versioned JSON documents (`model.json`, `checkpoint.json`).
//!
//! Reading goes in three passes so that errors say the most useful thing
//! first: JSON syntax (with line and column), then `format`/`version`, then
//! unknown layer names, and only then the typed decode, whose errors carry
//! the path of the failing field (via `serde_path_to_error`).

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::error::{ExportError, Result};
use crate::network::LAYER_TYPES;

/// Lowercase hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A document's bytes, as read, with their sha256.
#[derive(Debug, Clone)]
pub struct Source {
    /// The bytes read.
    pub bytes: Vec<u8>,
    /// Their sha256, lowercase hex.
    pub sha256: String,
}

/// Reads `path` and decodes it as a `format` document of `version`.
pub fn read<T: DeserializeOwned>(
    path: &Path,
    format: &'static str,
    version: u64,
) -> Result<(T, Source)> {
    let bytes = std::fs::read(path).map_err(|source| ExportError::Io {
        path: path.to_owned(),
        source,
    })?;
    let value = decode(path, &bytes, format, version)?;
    let sha256 = sha256_hex(&bytes);
    Ok((value, Source { bytes, sha256 }))
}

/// Decodes bytes already in memory (`path` is only used in messages).
pub fn decode<T: DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
    format: &'static str,
    version: u64,
) -> Result<T> {
    let value: Value = serde_json::from_slice(bytes).map_err(|e| json_error(path, ".", &e))?;
    check_header(path, &value, format, version)?;
    // A quantised model's layers are its own kinds.
    let known: &[&str] = if format == crate::qmodel::QMODEL_FORMAT {
        &crate::qmodel::QLAYER_TYPES
    } else {
        &LAYER_TYPES
    };
    check_layer_types(path, &value, String::new(), known)?;
    let mut track = serde_path_to_error::Track::new();
    let de = serde_path_to_error::Deserializer::new(value, &mut track);
    T::deserialize(de).map_err(|e| {
        let field = track.path().to_string();
        json_error(path, &field, &e)
    })
}

/// Pretty JSON with a trailing newline; floats use the shortest form that
/// reads back bit-exactly.
pub fn encode<T: Serialize>(doc: &T) -> Result<Vec<u8>, serde_json::Error> {
    let mut out = serde_json::to_vec_pretty(doc)?;
    out.push(b'\n');
    Ok(out)
}

fn json_error(path: &Path, field: &str, e: &serde_json::Error) -> ExportError {
    ExportError::Json {
        path: path.to_owned(),
        field: field.to_owned(),
        message: e.to_string(),
    }
}

fn check_header(path: &Path, value: &Value, format: &'static str, version: u64) -> Result<()> {
    let missing = |field: &str, want: &str| ExportError::Json {
        path: path.to_owned(),
        field: field.to_owned(),
        message: format!("missing or not {want}"),
    };
    let got = value
        .get("format")
        .and_then(Value::as_str)
        .ok_or_else(|| missing("format", "a string"))?;
    if got != format {
        return Err(ExportError::WrongFormat {
            path: path.to_owned(),
            expected: format,
            got: got.to_owned(),
        });
    }
    let got_version = value
        .get("version")
        .and_then(Value::as_u64)
        .ok_or_else(|| missing("version", "a non-negative integer"))?;
    if got_version != version {
        return Err(ExportError::UnsupportedVersion {
            path: path.to_owned(),
            format: format.to_owned(),
            version: got_version,
            supported: version,
        });
    }
    Ok(())
}

/// Walks every array under a key named `layers` and checks each `type`.
fn check_layer_types(path: &Path, value: &Value, at: String, known: &[&str]) -> Result<()> {
    match value {
        Value::Object(map) => {
            for (key, child) in map {
                let here = if at.is_empty() {
                    key.clone()
                } else {
                    format!("{at}.{key}")
                };
                if let (true, Value::Array(items)) = (key == "layers", child) {
                    for (i, item) in items.iter().enumerate() {
                        if let Some(fields) = item.as_object() {
                            for (k, v) in fields.iter().filter(|(_, v)| v.is_array()) {
                                check_numeric(path, v, &format!("{here}[{i}].{k}"))?;
                            }
                        }
                        if let Some(name) = item.get("type").and_then(Value::as_str) {
                            if !known.contains(&name) {
                                return Err(ExportError::UnknownLayer {
                                    path: path.to_owned(),
                                    field: format!("{here}[{i}].type"),
                                    name: name.to_owned(),
                                    known: known.join(", "),
                                });
                            }
                        }
                    }
                }
                check_layer_types(path, child, here, known)?;
            }
            Ok(())
        }
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, item)| check_layer_types(path, item, format!("{at}[{i}]"), known)),
        _ => Ok(()),
    }
}

/// Every leaf of a (nested) parameter array must be a number. serde cannot
/// report paths inside internally tagged enums (layers), so this pass does.
fn check_numeric(path: &Path, value: &Value, at: &str) -> Result<()> {
    match value {
        Value::Number(_) => Ok(()),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, item)| check_numeric(path, item, &format!("{at}[{i}]"))),
        other => Err(ExportError::Json {
            path: path.to_owned(),
            field: at.to_owned(),
            message: format!("is {other}, expected a number"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Doc {
        format: String,
        version: u64,
        inner: Inner,
    }
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Inner {
        x: f32,
    }

    fn err(text: &str) -> ExportError {
        decode::<Doc>(Path::new("m.json"), text.as_bytes(), "doc", 1).unwrap_err()
    }

    #[test]
    fn truncated_reports_line_and_column() {
        let e = err(r#"{"format": "doc", "version": 1, "inner": {"x": 1."#);
        assert!(
            matches!(&e, ExportError::Json { field, .. } if field == "."),
            "{e}"
        );
        assert!(e.to_string().contains("m.json"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let e = err(r#"{"format": "doc", "version": 1, "inner": {"x": "one"}}"#);
        assert!(
            matches!(&e, ExportError::Json { field, .. } if field == "inner.x"),
            "{e}"
        );
    }

    #[test]
    fn version_and_format_are_checked_first() {
        let e = err(r#"{"format": "doc", "version": 7, "inner": 3}"#);
        assert!(matches!(
            e,
            ExportError::UnsupportedVersion {
                version: 7,
                supported: 1,
                ..
            }
        ));
        let e = err(r#"{"format": "other", "version": 1}"#);
        assert!(matches!(e, ExportError::WrongFormat { .. }));
    }

    #[test]
    fn unknown_layer_is_named_with_its_path() {
        let e = err(
            r#"{"format": "doc", "version": 1, "net": {"layers": [{"type": "tanh"}, {"type": "conv2d"}]}}"#,
        );
        match e {
            ExportError::UnknownLayer { field, name, .. } => {
                assert_eq!(field, "net.layers[1].type");
                assert_eq!(name, "conv2d");
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn sha256_of_empty_input() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }
}
