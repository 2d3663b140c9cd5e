//! The field layout of every MCAP record, walked to check each length prefix against the bytes of its record before mcap parses (and allocates for) it.
//!
//! mcap's parser reads a string's `u32` length and allocates that many bytes
//! before it looks at how many are left, so one flipped bit can ask for
//! gigabytes; an attachment shorter than its CRC field makes it slice out of
//! range. [`check_layout`] walks the same layout (MCAP spec, records of
//! version 0) without allocating and refuses any length that runs past the
//! record or past the map that holds it, naming the field. Unknown opcodes
//! are opaque and pass (the format allows them). Extra bytes after the last
//! field pass too: the spec lets records grow new fields.

use mcap::records::op;

/// Checks that every length in the record `body` of `opcode` fits inside it.
pub fn check_layout(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut c = Fields { rest: body };
    match opcode {
        op::HEADER => {
            c.string("profile")?;
            c.string("library")?;
        }
        op::FOOTER => c.fixed("footer", 8 + 8 + 4)?,
        op::SCHEMA => {
            c.fixed("id", 2)?;
            c.string("name")?;
            c.string("encoding")?;
            c.bytes32("data")?;
        }
        op::CHANNEL => {
            c.fixed("id and schema_id", 4)?;
            c.string("topic")?;
            c.string("message_encoding")?;
            c.string_map("metadata")?;
        }
        op::MESSAGE => c.fixed("message header", 2 + 4 + 8 + 8)?,
        op::CHUNK => {
            c.fixed("chunk header", 8 + 8 + 8 + 4)?;
            c.string("compression")?;
            c.bytes64("records")?;
        }
        op::MESSAGE_INDEX => {
            c.fixed("channel_id", 2)?;
            c.fixed_map("records", 16)?;
        }
        op::CHUNK_INDEX => {
            c.fixed("chunk index header", 8 * 4)?;
            c.fixed_map("message_index_offsets", 2 + 8)?;
            c.fixed("message_index_length", 8)?;
            c.string("compression")?;
            c.fixed("sizes", 8 + 8)?;
        }
        op::ATTACHMENT => {
            c.fixed("log_time and create_time", 16)?;
            c.string("name")?;
            c.string("media_type")?;
            c.bytes64("data")?;
            c.fixed("crc", 4)?;
        }
        op::ATTACHMENT_INDEX => {
            c.fixed("attachment index header", 8 * 5)?;
            c.string("name")?;
            c.string("media_type")?;
        }
        op::STATISTICS => {
            c.fixed("counts and times", 8 + 2 + 4 * 4 + 8 + 8)?;
            c.fixed_map("channel_message_counts", 2 + 8)?;
        }
        op::METADATA => {
            c.string("name")?;
            c.string_map("metadata")?;
        }
        op::METADATA_INDEX => {
            c.fixed("offset and length", 16)?;
            c.string("name")?;
        }
        op::SUMMARY_OFFSET => c.fixed("summary offset", 1 + 8 + 8)?,
        op::DATA_END => c.fixed("data_section_crc", 4)?,
        _ => {}
    }
    Ok(())
}

/// A cursor over a record's fields.
struct Fields<'a> {
    rest: &'a [u8],
}

impl<'a> Fields<'a> {
    fn take(&mut self, field: &str, n: u64) -> Result<&'a [u8], String> {
        let left = self.rest.len();
        match usize::try_from(n).ok().filter(|n| *n <= left) {
            Some(n) => {
                let (head, tail) = self.rest.split_at(n);
                self.rest = tail;
                Ok(head)
            }
            None => Err(format!(
                "{field} needs {n} bytes, only {left} are left in the record"
            )),
        }
    }

    fn fixed(&mut self, field: &str, n: u64) -> Result<(), String> {
        self.take(field, n).map(|_| ())
    }

    fn len32(&mut self, field: &str) -> Result<u64, String> {
        let b = self.take(field, 4)?;
        Ok(u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
    }

    /// A `u32`-prefixed string (UTF-8 is mcap's to check).
    fn string(&mut self, field: &str) -> Result<(), String> {
        let n = self.len32(field)?;
        self.fixed(field, n)
    }

    fn bytes32(&mut self, field: &str) -> Result<(), String> {
        self.string(field)
    }

    fn bytes64(&mut self, field: &str) -> Result<(), String> {
        let b = self.take(field, 8)?;
        let mut le = [0u8; 8];
        le.copy_from_slice(b);
        self.fixed(field, u64::from_le_bytes(le))
    }

    /// A `u32` byte-length-prefixed map of strings to strings, each string inside the map.
    fn string_map(&mut self, field: &str) -> Result<(), String> {
        let n = self.len32(field)?;
        let mut inner = Fields {
            rest: self.take(field, n)?,
        };
        while !inner.rest.is_empty() {
            inner.string(&format!("{field} key"))?;
            inner.string(&format!("{field} value"))?;
        }
        Ok(())
    }

    /// A `u32` byte-length-prefixed map or array of `entry`-byte entries.
    fn fixed_map(&mut self, field: &str, entry: u64) -> Result<(), String> {
        let n = self.len32(field)?;
        if n % entry != 0 {
            return Err(format!(
                "{field} is {n} bytes, not a whole number of {entry}-byte entries"
            ));
        }
        self.fixed(field, n)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s);
        v
    }

    #[test]
    fn a_string_longer_than_its_record_is_refused_by_name() {
        let mut body = string(b"profile");
        body.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        body.extend_from_slice(b"lib");
        let e = check_layout(op::HEADER, &body).unwrap_err();
        assert!(e.contains("library needs 4294967280 bytes"), "{e}");
        let mut ok = string(b"profile");
        ok.extend(string(b"lib"));
        check_layout(op::HEADER, &ok).unwrap();
    }

    #[test]
    fn map_entries_must_stay_inside_the_map() {
        // Channel: ids, topic, encoding, then a map whose one key claims more
        // than the map's byte length though the record has room.
        let mut body = vec![1, 0, 0, 0];
        body.extend(string(b"/t"));
        body.extend(string(b"json"));
        let mut map = string(b"k");
        map.extend(string(b"v"));
        let mut bad = map.clone();
        bad[0] = 200;
        let mut good_body = body.clone();
        good_body.extend((map.len() as u32).to_le_bytes());
        good_body.extend(&map);
        check_layout(op::CHANNEL, &good_body).unwrap();
        body.extend((bad.len() as u32).to_le_bytes());
        body.extend(&bad);
        body.extend([0u8; 300]);
        let e = check_layout(op::CHANNEL, &body).unwrap_err();
        assert!(e.contains("metadata key"), "{e}");
    }

    #[test]
    fn an_attachment_shorter_than_its_crc_is_refused() {
        let mut body = vec![0u8; 16];
        body.extend(string(b"a"));
        body.extend(string(b"b"));
        body.extend(2u64.to_le_bytes());
        body.extend([7, 7]);
        let e = check_layout(op::ATTACHMENT, &body).unwrap_err();
        assert!(e.contains("crc"), "{e}");
        body.extend([0; 4]);
        check_layout(op::ATTACHMENT, &body).unwrap();
    }

    #[test]
    fn fixed_entry_maps_must_be_whole_entries() {
        let mut body = vec![0u8; 8 + 2 + 16 + 16];
        body.extend(15u32.to_le_bytes());
        body.extend([0u8; 15]);
        assert!(check_layout(op::STATISTICS, &body)
            .unwrap_err()
            .contains("10-byte"));
    }
}
