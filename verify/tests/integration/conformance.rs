//! The foxglove MCAP conformance corpus (416 variants) through our reader, streamed and time-ordered.
//!
//! The corpus is vendored in `fixtures/mcap-conformance` (override with
//! `GPO_MCAP_CONFORMANCE=DIR`); its README gives the provenance and defines
//! both expectations. Records become the corpus's JSON form: fields
//! sorted by name, integers as decimal strings, bytes as arrays of strings.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use std::borrow::Cow;

use gpo_verify::log::container::{scan, ReadOptions};
use gpo_verify::log::indexed::read_indexed;
use mcap::records::{Channel, Record, SchemaHeader};
use serde_json::{json, Value};

fn corpus() -> PathBuf {
    let dir = std::env::var_os("GPO_MCAP_CONFORMANCE").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/mcap-conformance"),
        PathBuf::from,
    );
    assert!(
        dir.is_dir(),
        "{}: the conformance corpus is missing (set GPO_MCAP_CONFORMANCE)",
        dir.display()
    );
    dir
}

fn s(x: impl ToString) -> Value {
    Value::String(x.to_string())
}

fn bytes(b: &[u8]) -> Value {
    Value::Array(b.iter().map(s).collect())
}

fn map<K: std::fmt::Display, V: std::fmt::Display>(m: &BTreeMap<K, V>) -> Value {
    Value::Object(m.iter().map(|(k, v)| (k.to_string(), s(v))).collect())
}

fn rec(kind: &str, mut fields: Vec<(&str, Value)>) -> Value {
    fields.sort_by(|a, b| a.0.cmp(b.0));
    let fields: Vec<Value> = fields.into_iter().map(|(k, v)| json!([k, v])).collect();
    json!({"type": kind, "fields": fields})
}

/// The corpus's JSON form of one record; `None` for message indexes, which
/// the streamed expectation omits.
fn to_json(r: &Record<'_>) -> Option<Value> {
    Some(match r {
        Record::Header(h) => rec(
            "Header",
            vec![("library", s(&h.library)), ("profile", s(&h.profile))],
        ),
        Record::Footer(f) => rec(
            "Footer",
            vec![
                ("summary_crc", s(f.summary_crc)),
                ("summary_offset_start", s(f.summary_offset_start)),
                ("summary_start", s(f.summary_start)),
            ],
        ),
        Record::Schema { header, data } => rec(
            "Schema",
            vec![
                ("data", bytes(data)),
                ("encoding", s(&header.encoding)),
                ("id", s(header.id)),
                ("name", s(&header.name)),
            ],
        ),
        Record::Channel(c) => rec(
            "Channel",
            vec![
                ("id", s(c.id)),
                ("message_encoding", s(&c.message_encoding)),
                ("metadata", map(&c.metadata)),
                ("schema_id", s(c.schema_id)),
                ("topic", s(&c.topic)),
            ],
        ),
        Record::Message { header, data } => rec(
            "Message",
            vec![
                ("channel_id", s(header.channel_id)),
                ("data", bytes(data)),
                ("log_time", s(header.log_time)),
                ("publish_time", s(header.publish_time)),
                ("sequence", s(header.sequence)),
            ],
        ),
        Record::MessageIndex(_) => return None,
        Record::ChunkIndex(c) => rec(
            "ChunkIndex",
            vec![
                ("chunk_length", s(c.chunk_length)),
                ("chunk_start_offset", s(c.chunk_start_offset)),
                ("compressed_size", s(c.compressed_size)),
                ("compression", s(&c.compression)),
                ("message_end_time", s(c.message_end_time)),
                ("message_index_length", s(c.message_index_length)),
                ("message_index_offsets", map(&c.message_index_offsets)),
                ("message_start_time", s(c.message_start_time)),
                ("uncompressed_size", s(c.uncompressed_size)),
            ],
        ),
        Record::Attachment { header, data, .. } => rec(
            "Attachment",
            vec![
                ("create_time", s(header.create_time)),
                ("data", bytes(data)),
                ("log_time", s(header.log_time)),
                ("media_type", s(&header.media_type)),
                ("name", s(&header.name)),
            ],
        ),
        Record::AttachmentIndex(a) => rec(
            "AttachmentIndex",
            vec![
                ("create_time", s(a.create_time)),
                ("data_size", s(a.data_size)),
                ("length", s(a.length)),
                ("log_time", s(a.log_time)),
                ("media_type", s(&a.media_type)),
                ("name", s(&a.name)),
                ("offset", s(a.offset)),
            ],
        ),
        Record::Statistics(st) => rec(
            "Statistics",
            vec![
                ("attachment_count", s(st.attachment_count)),
                ("channel_count", s(st.channel_count)),
                ("channel_message_counts", map(&st.channel_message_counts)),
                ("chunk_count", s(st.chunk_count)),
                ("message_count", s(st.message_count)),
                ("message_end_time", s(st.message_end_time)),
                ("message_start_time", s(st.message_start_time)),
                ("metadata_count", s(st.metadata_count)),
                ("schema_count", s(st.schema_count)),
            ],
        ),
        Record::Metadata(m) => rec(
            "Metadata",
            vec![("metadata", map(&m.metadata)), ("name", s(&m.name))],
        ),
        Record::MetadataIndex(m) => rec(
            "MetadataIndex",
            vec![
                ("length", s(m.length)),
                ("name", s(&m.name)),
                ("offset", s(m.offset)),
            ],
        ),
        Record::SummaryOffset(o) => rec(
            "SummaryOffset",
            vec![
                ("group_length", s(o.group_length)),
                ("group_opcode", s(o.group_opcode)),
                ("group_start", s(o.group_start)),
            ],
        ),
        Record::DataEnd(d) => rec("DataEnd", vec![("data_section_crc", s(d.data_section_crc))]),
        Record::Chunk { .. } => panic!("chunks are flattened by the reader"),
        Record::Unknown { opcode, .. } => panic!("unknown opcode {opcode:#04x} in the corpus"),
    })
}

fn field<'a>(r: &'a Value, name: &str) -> &'a Value {
    r["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == name)
        .map(|f| &f[1])
        .unwrap()
}

/// The indexed expectation from the streamed one (README: unique schemas and
/// channels by id, messages stably sorted by log time, statistics if present).
fn indexed(records: &[Value]) -> Value {
    let by_id = |kind: &str| {
        let mut m = BTreeMap::new();
        for r in records.iter().filter(|r| r["type"] == kind) {
            m.entry(field(r, "id").as_str().unwrap().parse::<u64>().unwrap())
                .or_insert_with(|| r.clone());
        }
        Value::Array(m.into_values().collect())
    };
    let mut messages: Vec<&Value> = records.iter().filter(|r| r["type"] == "Message").collect();
    messages.sort_by_key(|r| {
        field(r, "log_time")
            .as_str()
            .unwrap()
            .parse::<u64>()
            .unwrap()
    });
    let stats: Vec<&Value> = records
        .iter()
        .filter(|r| r["type"] == "Statistics")
        .collect();
    json!({"schemas": by_id("Schema"), "channels": by_id("Channel"), "messages": messages, "statistics": stats})
}

/// Our indexed read in the corpus's indexed form.
fn indexed_json(ix: &gpo_verify::log::indexed::Indexed) -> Value {
    let schemas: Vec<Value> = ix
        .schemas
        .iter()
        .filter_map(|(id, (name, encoding, data))| {
            to_json(&Record::Schema {
                header: SchemaHeader {
                    id: *id,
                    name: name.clone(),
                    encoding: encoding.clone(),
                },
                data: Cow::Borrowed(data),
            })
        })
        .collect();
    let channels: Vec<Value> = ix
        .channels
        .iter()
        .filter_map(|(id, c)| {
            to_json(&Record::Channel(Channel {
                id: *id,
                schema_id: c.schema_id,
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                metadata: c.metadata.clone(),
            }))
        })
        .collect();
    let messages: Vec<Value> = ix
        .messages
        .iter()
        .filter_map(|(h, d)| {
            to_json(&Record::Message {
                header: *h,
                data: Cow::Borrowed(d),
            })
        })
        .collect();
    let stats: Vec<Value> = ix
        .statistics
        .iter()
        .filter_map(|s| to_json(&Record::Statistics(s.clone())))
        .collect();
    json!({"schemas": schemas, "channels": channels, "messages": messages, "statistics": stats})
}

#[test]
fn conformance_corpus_streamed_and_time_ordered() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus())
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).into_iter().flatten())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 416, "the corpus has 416 variants");
    let mut failures = Vec::new();
    let mut indexed_checked = 0;
    for path in &files {
        let expected: Value =
            serde_json::from_slice(&std::fs::read(path.with_extension("json")).unwrap()).unwrap();
        let features: Vec<&str> = expected["meta"]["variant"]["features"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap())
            .collect();
        let expected = expected["records"].as_array().unwrap().clone();
        let bytes = std::fs::read(path).unwrap();
        // The indexed expectation, where the upstream Rust indexed runner
        // applies it: variants with messages and ch, chx, rch, rsh.
        let has_messages = expected.iter().any(|r| r["type"] == "Message");
        if has_messages
            && ["ch", "chx", "rch", "rsh"]
                .iter()
                .all(|f| features.contains(f))
        {
            indexed_checked += 1;
            match read_indexed(&bytes, ReadOptions::default()) {
                Ok(ix) => {
                    if indexed_json(&ix) != indexed(&expected) {
                        failures.push(format!("{}: indexed read differs", path.display()));
                    }
                }
                Err(e) => failures.push(format!("{}: indexed: {e:?}", path.display())),
            }
        }
        let out = scan(&bytes, ReadOptions::default());
        if let Some(e) = out.error {
            failures.push(format!("{}: {e:?}", path.display()));
            continue;
        }
        let got: Vec<Value> = out.records.iter().filter_map(|(_, r)| to_json(r)).collect();
        if got != expected {
            failures.push(format!("{}: streamed records differ", path.display()));
            continue;
        }
        // The time-ordered view a replay uses must match the indexed expectation.
        let ordered: Vec<Value> = out
            .messages_by_time()
            .iter()
            .filter_map(|r| to_json(r))
            .collect();
        if Value::Array(ordered) != indexed(&expected)["messages"] {
            failures.push(format!("{}: time-ordered messages differ", path.display()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 416 failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    eprintln!(
        "416 variants streamed and time-ordered, {indexed_checked} also read through the index"
    );
    assert!(
        indexed_checked >= 20,
        "only {indexed_checked} variants had an index"
    );
}
