//! A byte-level MCAP writer for tests: files mcap's writer would refuse to produce (undefined channels, lying statistics, decompression bombs).
//!
//! Layouts follow the MCAP specification (records of version 0). CRCs are
//! written as 0 ("not computed"), which readers must accept.
#![allow(dead_code)]

use std::collections::BTreeMap;

use gpo_verify::log::step::{encode_json, JSON_SCHEMA, SCHEMA_NAME, TOPIC};
use gpo_verify::log::{LogMeta, Step};

pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// A file being assembled record by record.
pub struct Raw {
    pub bytes: Vec<u8>,
}

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend((s.len() as u32).to_le_bytes());
    out.extend(s.as_bytes());
}

fn string_map(out: &mut Vec<u8>, m: &BTreeMap<String, String>) {
    let mut inner = Vec::new();
    for (k, v) in m {
        string(&mut inner, k);
        string(&mut inner, v);
    }
    out.extend((inner.len() as u32).to_le_bytes());
    out.extend(inner);
}

/// One framed record: opcode, u64 length, body.
pub fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend((body.len() as u64).to_le_bytes());
    r.extend(body);
    r
}

pub fn message_record(channel: u16, seq: u32, log_time: u64, data: &[u8]) -> Vec<u8> {
    let mut b = channel.to_le_bytes().to_vec();
    b.extend(seq.to_le_bytes());
    b.extend(log_time.to_le_bytes());
    b.extend(log_time.to_le_bytes());
    b.extend(data);
    record(0x05, &b)
}

impl Raw {
    /// Magic and header.
    pub fn new() -> Self {
        let mut r = Raw {
            bytes: MAGIC.to_vec(),
        };
        let mut b = Vec::new();
        string(&mut b, "");
        string(&mut b, "raw_mcap test writer");
        r.push(0x01, &b);
        r
    }

    pub fn push(&mut self, opcode: u8, body: &[u8]) -> u64 {
        let at = self.bytes.len() as u64;
        self.bytes.extend(record(opcode, body));
        at
    }

    pub fn schema(&mut self, id: u16, name: &str, encoding: &str, data: &[u8]) {
        let mut b = id.to_le_bytes().to_vec();
        string(&mut b, name);
        string(&mut b, encoding);
        b.extend((data.len() as u32).to_le_bytes());
        b.extend(data);
        self.push(0x03, &b);
    }

    pub fn channel(&mut self, id: u16, schema: u16, topic: &str, encoding: &str) {
        let mut b = id.to_le_bytes().to_vec();
        b.extend(schema.to_le_bytes());
        string(&mut b, topic);
        string(&mut b, encoding);
        string_map(&mut b, &BTreeMap::new());
        self.push(0x04, &b);
    }

    pub fn metadata(&mut self, name: &str, m: &BTreeMap<String, String>) {
        let mut b = Vec::new();
        string(&mut b, name);
        string_map(&mut b, m);
        self.push(0x0C, &b);
    }

    /// The step schema (id 1), the step channel (`channel`) and the gpo metadata.
    pub fn gpo_preamble(&mut self, channel: u16, meta: &LogMeta) {
        self.schema(1, SCHEMA_NAME, "jsonschema", JSON_SCHEMA.as_bytes());
        self.channel(channel, 1, TOPIC, "json");
        self.metadata("gpo", &meta.to_map());
    }

    pub fn message(&mut self, channel: u16, seq: u32, log_time: u64, data: &[u8]) {
        self.bytes
            .extend(message_record(channel, seq, log_time, data));
    }

    pub fn step(&mut self, channel: u16, seq: u32, s: &Step) {
        self.message(channel, seq, s.log_time, &encode_json(s));
    }

    /// A zstd chunk holding `records` (framed records), declaring `declared`
    /// uncompressed bytes (their true length unless a test lies).
    pub fn chunk_zstd(&mut self, records: &[u8], declared: u64) {
        let compressed = zstd::bulk::compress(records, 1).unwrap();
        self.chunk_raw(&compressed, "zstd", declared);
    }

    pub fn chunk_raw(&mut self, data: &[u8], compression: &str, declared: u64) {
        let mut b = 0u64.to_le_bytes().to_vec();
        b.extend(u64::MAX.to_le_bytes());
        b.extend(declared.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        string(&mut b, compression);
        b.extend((data.len() as u64).to_le_bytes());
        b.extend(data);
        self.push(0x06, &b);
    }

    /// Data end, an optional statistics record `(message_count, per-channel
    /// counts)` as the summary, footer and magic.
    pub fn finish(mut self, stats: Option<(u64, &[(u16, u64)])>) -> Vec<u8> {
        self.push(0x0F, &0u32.to_le_bytes());
        let mut summary_start = 0u64;
        if let Some((count, per_channel)) = stats {
            let mut b = count.to_le_bytes().to_vec();
            b.extend(1u16.to_le_bytes());
            for n in [1u32, 0, 1, 0] {
                b.extend(n.to_le_bytes());
            }
            b.extend(0u64.to_le_bytes());
            b.extend(u64::MAX.to_le_bytes());
            let mut m = Vec::new();
            for (c, n) in per_channel {
                m.extend(c.to_le_bytes());
                m.extend(n.to_le_bytes());
            }
            b.extend((m.len() as u32).to_le_bytes());
            b.extend(m);
            summary_start = self.push(0x0B, &b);
        }
        let mut f = summary_start.to_le_bytes().to_vec();
        f.extend(0u64.to_le_bytes());
        f.extend(0u32.to_le_bytes());
        self.push(0x02, &f);
        self.bytes.extend(MAGIC);
        self.bytes
    }
}
