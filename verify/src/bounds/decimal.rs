//! f32 values written as the decimal of their exact value, so that a reader in f64 gets the same point back (inside the box it came from).
//!
//! The shortest decimal that reads back as the same *f32* (what `{:?}` and
//! serde print for an `f32`) can read back as an f64 up to half an f32 ulp
//! away: `0.1f32` prints as `0.1`, which in f64 is below `0.1f32`, and so
//! below a box's lower end of `0.1f32`. Printed through f64 instead, the
//! decimal denotes the f32's exact value in f64, and also reads back as the
//! same f32.

/// The exact values of `v`, for printing.
pub fn exact(v: &[f32]) -> Vec<f64> {
    v.iter().map(|x| f64::from(*x)).collect()
}

/// The exact values of each row of `v` (hidden states), for printing.
pub fn exact_nested(v: &[Vec<f32>]) -> Vec<Vec<f64>> {
    v.iter().map(|r| exact(r)).collect()
}

/// `serialize_with` for a `Vec<f32>`.
pub fn vec<S: serde::Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&exact(v), s)
}

/// `serialize_with` for a `Vec<Vec<f32>>`.
pub fn nested<S: serde::Serializer>(v: &[Vec<f32>], s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&exact_nested(v), s)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn printed_values_read_back_exactly_in_f64_and_f32() {
        for x in [0.1f32, -0.3, 1.0e-39, 3.4e38, 1.0 / 3.0] {
            let text = format!("{:?}", exact(&[x])[0]);
            assert_eq!(text.parse::<f64>().unwrap(), f64::from(x), "{text}");
            assert_eq!(text.parse::<f32>().unwrap(), x, "{text}");
        }
        // The trap: f32's own shortest decimal reads back below the f32 in f64.
        assert!(format!("{:?}", 0.1f32).parse::<f64>().unwrap() < f64::from(0.1f32));
        let json = serde_json::to_string(&serde_json::json!(exact(&[0.1]))).unwrap();
        assert_eq!(json, "[0.10000000149011612]");
    }
}
