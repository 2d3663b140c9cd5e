//! One-pass parser for `/gpo/step` JSON bodies in the plain form writers produce, with serde_json as the fallback for everything else.
//!
//! serde_json spends about 0.7 µs on a cart-pole step body, most of a
//! replay's reading time. This parser takes a strict subset of JSON: an
//! object of the step's keys (no escapes, each at most once), unsigned
//! integers for `episode` and `step`, arrays of numbers, a number for
//! `reward`, `true`/`false` for `done`, JSON whitespace anywhere. Anything
//! else (`null`, an escape, an unknown or repeated key, a number out of
//! range, trailing bytes) returns `None` and [`super::step::decode_json`]
//! hands the body to serde_json, which accepts or names the problem.
//!
//! On what it accepts it gives serde_json's value, bit for bit: a float is
//! correctly rounded to its type (`f32` for the arrays, `f64` for `reward`),
//! as serde_json's `float_roundtrip` parses it; an integer token is cast
//! from `u64` or `i64` (serde's visitors); `-0` is `-0.0`; a value past its
//! type's range is refused, as serde_json refuses it. The tests and the `step_message` fuzz
//! target check the agreement on arbitrary bodies.

use super::step::Step;

/// The step `data` holds if it is in the fast form; `None` otherwise (which
/// says nothing about whether it is valid).
pub(crate) fn parse(data: &[u8]) -> Option<Step> {
    // One UTF-8 check for the body, so that number tokens are `&str` slices
    // without a check each (JSON outside strings is ASCII anyway).
    let text = std::str::from_utf8(data).ok()?;
    let mut c = Cursor {
        s: text,
        b: data,
        i: 0,
    };
    let mut fields = Fields::default();
    c.expect(b'{')?;
    if c.peek()? == b'}' {
        c.i += 1;
    } else {
        loop {
            let key = c.key()?;
            c.expect(b':')?;
            fields.set(key, &mut c)?;
            match c.peek()? {
                b',' => c.i += 1,
                b'}' => {
                    c.i += 1;
                    break;
                }
                _ => return None,
            }
        }
    }
    c.skip_ws();
    if c.i != data.len() {
        return None;
    }
    Some(Step {
        log_time: 0,
        episode: fields.episode?,
        step: fields.step?,
        obs: fields.obs?,
        action: fields.action?,
        applied: fields.applied,
        state: fields.state,
        reward: fields.reward,
        done: fields.done,
    })
}

/// The fields read so far; a second occurrence of any is refused.
#[derive(Default)]
struct Fields {
    episode: Option<u64>,
    step: Option<u64>,
    obs: Option<Vec<f32>>,
    action: Option<Vec<f32>>,
    applied: Option<Vec<f32>>,
    state: Option<Vec<f32>>,
    reward: Option<f64>,
    done: Option<bool>,
}

impl Fields {
    fn set(&mut self, key: &[u8], c: &mut Cursor<'_>) -> Option<()> {
        fn once<T>(slot: &mut Option<T>, v: Option<T>) -> Option<()> {
            if slot.is_some() {
                return None;
            }
            *slot = Some(v?);
            Some(())
        }
        match key {
            b"episode" => once(&mut self.episode, c.unsigned()),
            b"step" => once(&mut self.step, c.unsigned()),
            b"obs" => once(&mut self.obs, c.floats()),
            b"action" => once(&mut self.action, c.floats()),
            b"applied" => once(&mut self.applied, c.floats()),
            b"state" => once(&mut self.state, c.floats()),
            b"reward" => once(&mut self.reward, c.number().and_then(Number::f64)),
            b"done" => once(&mut self.done, c.boolean()),
            _ => None,
        }
    }
}

struct Cursor<'a> {
    /// The body, and the same bytes as bytes.
    s: &'a str,
    b: &'a [u8],
    i: usize,
}

/// A number token: its text, whether it is an integer (no fraction, no
/// exponent), and its value as `digits · 10^exp10` where that fits
/// (`None` past 19 digits, leading zeros counted, or an exponent past `i32`).
struct Number<'a> {
    text: &'a str,
    integer: bool,
    decimal: Option<Decimal>,
}

/// A token's magnitude as an integer mantissa and a power of ten.
#[derive(Clone, Copy)]
struct Decimal {
    negative: bool,
    digits: u64,
    exp10: i32,
}

/// `10^k` for `k` in `0..=22`: every one exact in `f64` (`5^22 < 2^53`).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

impl Decimal {
    /// The value correctly rounded to `f64`, where one IEEE operation on
    /// exact operands gives it (Clinger's fast path: `digits < 2^53` and
    /// `|exp10| ≤ 22`, so both operands are exact and the one rounding is
    /// the only one); `None` otherwise.
    fn f64_exact(self) -> Option<f64> {
        if self.digits >= 1 << 53 {
            return None;
        }
        let m = self.digits as f64;
        let p = *POW10.get(self.exp10.unsigned_abs() as usize)?;
        let v = if self.exp10 < 0 { m / p } else { m * p };
        Some(if self.negative { -v } else { v })
    }

    /// The value correctly rounded to `f32`, through the `f64` fast path:
    /// the `f64` result `d` is the true value rounded once, and `f32`'s
    /// midpoints are `f64` values, so `d` lies strictly on the true value's
    /// side of every midpoint unless it is one, and rounding `d` to `f32`
    /// then rounds the true value. A `d` on a midpoint (its low 29 bits
    /// `1 << 28`) is left to the full parser. The fast path's range,
    /// `[1e-22, 2^53·1e22)`, holds no `f32` subnormal and no overflow.
    fn f32_exact(self) -> Option<f32> {
        let d = self.f64_exact()?;
        const LOW: u64 = (1 << 29) - 1;
        if d.to_bits() & LOW == 1 << 28 {
            return None;
        }
        Some(d as f32)
    }
}

impl Number<'_> {
    /// serde_json's `f64`: integer tokens through `u64`/`i64` where they
    /// fit (`-0` is a float there), others correctly rounded; overflow refused.
    fn f64(self) -> Option<f64> {
        let v = match (self.integer, self.text.strip_prefix('-')) {
            (true, None) => self.text.parse::<u64>().ok()? as f64,
            (true, Some(digits)) if digits != "0" => self.text.parse::<i64>().ok()? as f64,
            _ => match self.decimal.and_then(Decimal::f64_exact) {
                Some(v) => v,
                None => self.text.parse::<f64>().ok()?,
            },
        };
        v.is_finite().then_some(v)
    }

    /// serde_json's `f32`: integer tokens cast from `u64`/`i64`, others
    /// correctly rounded to `f32` directly (not through `f64`, which can
    /// round twice); a value past `f32`'s range refused.
    fn f32(self) -> Option<f32> {
        let v = match (self.integer, self.text.strip_prefix('-')) {
            (true, None) => self.text.parse::<u64>().ok()? as f32,
            (true, Some(digits)) if digits != "0" => self.text.parse::<i64>().ok()? as f32,
            _ => match self.decimal.and_then(Decimal::f32_exact) {
                Some(v) => v,
                None => self.text.parse::<f32>().ok()?,
            },
        };
        v.is_finite().then_some(v)
    }
}

impl<'a> Cursor<'a> {
    fn skip_ws(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.b.get(self.i) {
            self.i += 1;
        }
    }

    /// The next byte after whitespace, not consumed.
    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.b.get(self.i).copied()
    }

    fn expect(&mut self, byte: u8) -> Option<()> {
        (self.peek()? == byte).then(|| self.i += 1)
    }

    /// A key's bytes, between quotes, without escapes or control characters.
    fn key(&mut self) -> Option<&'a [u8]> {
        self.expect(b'"')?;
        let start = self.i;
        loop {
            match *self.b.get(self.i)? {
                b'"' => break,
                b'\\' | 0..=0x1f => return None,
                _ => self.i += 1,
            }
        }
        let key = self.b.get(start..self.i)?;
        self.i += 1;
        Some(key)
    }

    /// Skips a run of digits, folding them into `acc` (which wraps past
    /// 19 digits: [`Cursor::number`] counts them and drops the value);
    /// returns how many there were.
    fn digits(&mut self, acc: &mut u64) -> usize {
        // Local copies, so the loop keeps them in registers.
        let (b, start) = (self.b, self.i);
        let (mut i, mut a) = (start, *acc);
        while let Some(&c) = b.get(i) {
            let d = c.wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            a = a.wrapping_mul(10).wrapping_add(u64::from(d));
            i += 1;
        }
        self.i = i;
        *acc = a;
        i - start
    }

    /// A token of JSON's number grammar: `-? (0 | [1-9][0-9]*) (. [0-9]+)? ([eE] [+-]? [0-9]+)?`.
    fn number(&mut self) -> Option<Number<'a>> {
        self.skip_ws();
        let start = self.i;
        let negative = self.b.get(self.i) == Some(&b'-');
        if negative {
            self.i += 1;
        }
        // Up to 19 digits, leading zeros included, fit a u64 (10^19 - 1 < 2^64).
        let mut digits = 0u64;
        let mut count = match self.b.get(self.i)? {
            b'0' => {
                self.i += 1;
                1
            }
            b'1'..=b'9' => self.digits(&mut digits),
            _ => return None,
        };
        let mut integer = true;
        let mut exp10: Option<i64> = Some(0);
        if self.b.get(self.i) == Some(&b'.') {
            self.i += 1;
            integer = false;
            let n = self.digits(&mut digits);
            if n == 0 {
                return None;
            }
            count = count.saturating_add(n);
            exp10 = i64::try_from(n).ok().map(|n| -n);
        }
        if let Some(b'e' | b'E') = self.b.get(self.i) {
            self.i += 1;
            integer = false;
            let sign = match self.b.get(self.i) {
                Some(b'-') => {
                    self.i += 1;
                    -1
                }
                Some(b'+') => {
                    self.i += 1;
                    1
                }
                _ => 1,
            };
            let mut e = 0u64;
            let n = self.digits(&mut e);
            if n == 0 {
                return None;
            }
            exp10 = exp10
                .filter(|_| n <= 18)
                .and_then(|a| a.checked_add(sign * i64::try_from(e).ok()?));
        }
        // ASCII by construction, so both ends are character boundaries.
        let text = self.s.get(start..self.i)?;
        let decimal = exp10
            .and_then(|e| i32::try_from(e).ok())
            .filter(|_| count <= 19)
            .map(|exp10| Decimal {
                negative,
                digits,
                exp10,
            });
        Some(Number {
            text,
            integer,
            decimal,
        })
    }

    fn unsigned(&mut self) -> Option<u64> {
        let n = self.number()?;
        match n.decimal {
            Some(d) if n.integer && !d.negative => Some(d.digits),
            _ => None,
        }
    }

    fn floats(&mut self) -> Option<Vec<f32>> {
        self.expect(b'[')?;
        let mut v = Vec::with_capacity(8);
        if self.peek()? == b']' {
            self.i += 1;
            return Some(v);
        }
        loop {
            v.push(self.number()?.f32()?);
            match self.peek()? {
                b',' => self.i += 1,
                b']' => {
                    self.i += 1;
                    return Some(v);
                }
                _ => return None,
            }
        }
    }

    fn boolean(&mut self) -> Option<bool> {
        self.skip_ws();
        let rest = self.b.get(self.i..)?;
        let (value, len) = if rest.starts_with(b"true") {
            (true, 4)
        } else if rest.starts_with(b"false") {
            (false, 5)
        } else {
            return None;
        };
        self.i += len;
        Some(value)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    /// serde_json's answer for `data`, as `decode_json` gave it before the fast path.
    fn serde(data: &[u8]) -> Option<Step> {
        serde_json::from_slice::<Step>(data).ok()
    }

    /// Where the fast path accepts, serde_json accepts with the same bits.
    fn agrees(data: &[u8]) -> Result<(), TestCaseError> {
        if let Some(fast) = parse(data) {
            let slow = serde(data);
            prop_assert!(
                slow.is_some(),
                "fast accepted what serde_json refuses: {}",
                String::from_utf8_lossy(data)
            );
            prop_assert_eq!(fast.bit_pattern(), slow.unwrap().bit_pattern());
        }
        Ok(())
    }

    #[test]
    fn writer_bodies_take_the_fast_path() {
        let body = br#"{"episode":0,"step":1,"obs":[0.58136237,0.22922847],"action":[-0.005690098],"state":[-0.014537128,-0.040999275,-0.009994273,-0.005986613],"reward":1.0,"done":false}"#;
        let fast = parse(body).expect("fast form");
        assert_eq!(fast.bit_pattern(), serde(body).unwrap().bit_pattern());
        let spaced =
            b" {\n \"obs\" : [ 1 , -0 , 2.5e-3 ] ,\t\"action\":[],\"step\":7,\"episode\":3 }\r\n";
        let fast = parse(spaced).expect("fast form");
        assert_eq!(fast.obs[1].to_bits(), (-0.0f32).to_bits());
        assert_eq!(fast.bit_pattern(), serde(spaced).unwrap().bit_pattern());
    }

    #[test]
    fn outside_the_fast_form_falls_back() {
        for body in [
            &br#"{"episode":0,"step":0,"obs":[],"action":[],"state":null}"#[..],
            br#"{"episode":0,"step":0,"obs":[],"action":[],"ob\u0073":[]}"#,
            br#"{"episode":0,"step":0,"obs":[],"action":[],"extra":1}"#,
            br#"{"episode":0,"episode":0,"step":0,"obs":[],"action":[]}"#,
            br#"{"episode":0,"step":0,"obs":[1e39],"action":[]}"#,
            br#"{"episode":0,"step":0,"obs":[01],"action":[]}"#,
            br#"{"episode":-0,"step":0,"obs":[],"action":[]}"#,
            br#"{"episode":1.0,"step":0,"obs":[],"action":[]}"#,
            br#"{"episode":18446744073709551616,"step":0,"obs":[],"action":[]}"#,
            br#"{"episode":0,"step":0,"obs":[],"action":[]} x"#,
            br#"{"episode":0,"step":0,"obs":[],"action":[],"done":truex}"#,
            br#"{"step":0,"obs":[],"action":[]}"#,
            br#"{"episode":0,"step":0,"obs":[1,],"action":[]}"#,
        ] {
            assert!(parse(body).is_none(), "{}", String::from_utf8_lossy(body));
        }
    }

    /// The token's `f32` as the fast form reads it in an array.
    fn fast_f32(text: &str) -> Option<f32> {
        let mut c = Cursor {
            s: text,
            b: text.as_bytes(),
            i: 0,
        };
        let n = c.number()?;
        (c.i == text.len()).then_some(())?;
        n.f32()
    }

    #[test]
    fn decimal_fast_path_leaves_midpoints_to_the_full_parser() {
        // 2^24 + 1 and 2^24 + 3 are f32 midpoints, exact in f64: ties go to even.
        assert_eq!(fast_f32("16777217.0"), Some(16_777_216.0));
        assert_eq!(fast_f32("16777219.0"), Some(16_777_220.0));
        assert_eq!(fast_f32("1.6777217e7"), Some(16_777_216.0));
        // Just either side of the first midpoint.
        assert_eq!(fast_f32("16777217.000001"), Some(16_777_218.0));
        assert_eq!(fast_f32("16777216.999999"), Some(16_777_216.0));
        for text in [
            "0.1",
            "-0.0",
            "1e-22",
            "9007199254740991e22",
            "3.4028235e38",
            "1e-45",
        ] {
            assert_eq!(
                fast_f32(text).map(f32::to_bits),
                text.parse::<f32>().ok().map(f32::to_bits),
                "{text}"
            );
        }
    }

    /// JSON number texts around the edges of both parsers: signs, zeros,
    /// exponents near the ranges, long mantissas near `f32` midpoints.
    fn number_text() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<f32>()
                .prop_filter("finite", |v| v.is_finite())
                .prop_map(|v| format!("{v:?}")),
            any::<f32>()
                .prop_filter("finite", |v| v.is_finite())
                .prop_map(|v| format!("{v:e}")),
            (any::<u32>(), 0u32..1u32 << 8).prop_map(|(b, low)| {
                // Near the midpoint between two f32s, with extra digits.
                let x = f32::from_bits(b & 0x7f7f_ffff);
                let next = f32::from_bits((b & 0x7f7f_ffff) + 1);
                let mid = (f64::from(x) + f64::from(next)) / 2.0;
                format!("{:.*e}", 8 + (low % 12) as usize, mid)
            }),
            "-?(0|[1-9][0-9]{0,21})(\\.[0-9]{1,25})?([eE][+-]?[0-9]{1,3})?",
            Just("-0".to_string()),
            Just("9223372036854775808".to_string()),
            Just("-9223372036854775809".to_string()),
        ]
    }

    fn ws() -> impl Strategy<Value = String> {
        "[ \t\r\n]{0,2}"
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

        #[test]
        fn fast_path_agrees_with_serde_json_on_numbers(
            obs in proptest::collection::vec(number_text(), 0..5),
            reward in number_text(),
            episode in "(0|[1-9][0-9]{0,20}|-0|1\\.0)",
            sp in ws(),
        ) {
            let body = format!(
                "{{{sp}\"episode\"{sp}:{sp}{episode},\"step\":0,\"obs\":[{}],\"action\":[{sp}],\"reward\":{reward}}}",
                obs.join(&format!("{sp},{sp}"))
            );
            agrees(body.as_bytes())?;
        }

        #[test]
        fn decimal_fast_path_rounds_as_the_standard_parser(
            digits in "[1-9][0-9]{0,17}",
            point in 0usize..18,
            exp in -30i32..30,
        ) {
            // Mantissas and exponents in and around the fast path's range.
            let cut = point.min(digits.len() - 1);
            let text = format!("{}.{}0e{exp}", &digits[..=cut], &digits[cut + 1..]);
            let want = text.parse::<f32>().ok().filter(|v| v.is_finite()).map(f32::to_bits);
            prop_assert_eq!(fast_f32(&text).map(f32::to_bits), want, "{}", text);
            let neg = format!("-{text}");
            prop_assert_eq!(
                fast_f32(&neg).map(f32::to_bits),
                want.map(|b| b ^ 0x8000_0000),
                "{}",
                neg
            );
        }

        #[test]
        fn fast_path_agrees_with_serde_json_on_any_bytes(
            data in proptest::collection::vec(any::<u8>(), 0..96),
        ) {
            agrees(&data)?;
        }

        #[test]
        fn fast_path_agrees_with_serde_json_on_mutated_bodies(
            at in 0usize..200, byte in any::<u8>(), cut in 0usize..200,
        ) {
            let mut body = br#"{"episode":0,"step":1,"obs":[0.58136237,0.22922847],"action":[-0.005690098],"applied":[0.5],"state":[-0.014537128,-0.040999275],"reward":1.0,"done":true}"#.to_vec();
            let n = body.len();
            body[at % n] = byte;
            body.truncate(n - cut % 8);
            agrees(&body)?;
        }
    }
}
