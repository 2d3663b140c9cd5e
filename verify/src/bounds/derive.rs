//! A spec derived from a task's actuator limits and a log's observed range: what `gpo pipeline` certifies.
//!
//! For each action `i` with limits `[lo, hi]`:
//! - a **required** property: the action stays in `[lo, hi]` over the box of
//!   every observation logged in `log`, each range widened by `margin` (a
//!   fraction of it) on both sides;
//! - with `saturation > 0`, a **finding** (`required = false`): the action
//!   stays at least `saturation·(hi − lo)` inside the limits over the same
//!   box. A tanh head that saturates violates it; that is worth reporting, but
//!   the limits still hold, so it does not fail the check.

use std::fmt::Write as _;
use std::path::PathBuf;

use super::spec::SpecError;

/// How to derive the spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Derivation<'a> {
    /// The task, named in the file's comment.
    pub task: &'a str,
    /// Lower actuator limits, `[A]`.
    pub low: &'a [f32],
    /// Upper actuator limits, `[A]`.
    pub high: &'a [f32],
    /// The log whose observed range is the box, relative to the spec file.
    pub log: &'a str,
    /// Fraction of each observed range added on both sides (≥ 0).
    pub margin: f64,
    /// Fraction of each action range the finding keeps off the limits, in
    /// `[0, 0.5)`; 0 leaves the findings out.
    pub saturation: f64,
    /// Time budget per property (s).
    pub time_limit_s: f64,
}

/// `spec.toml` text for `d`, or the field that makes it meaningless.
pub fn actuator_spec(d: &Derivation<'_>) -> Result<String, SpecError> {
    let err = |field: &str, reason: String| SpecError {
        path: PathBuf::from("<derived spec>"),
        field: field.to_owned(),
        reason,
    };
    if d.low.len() != d.high.len() || d.low.is_empty() {
        return Err(err(
            "limits",
            format!(
                "{} lower and {} upper limits: need one pair per action",
                d.low.len(),
                d.high.len()
            ),
        ));
    }
    if let Some(i) = (0..d.low.len())
        .find(|&i| !(d.low[i].is_finite() && d.high[i].is_finite() && d.low[i] <= d.high[i]))
    {
        return Err(err(
            &format!("limits[{i}]"),
            format!("is [{}, {}]: need finite low ≤ high", d.low[i], d.high[i]),
        ));
    }
    if !(d.margin.is_finite() && d.margin >= 0.0) {
        return Err(err(
            "margin",
            format!("is {}, expected a fraction ≥ 0", d.margin),
        ));
    }
    if !(0.0..0.5).contains(&d.saturation) {
        return Err(err(
            "saturation",
            format!("is {}, expected a fraction in [0, 0.5)", d.saturation),
        ));
    }
    if !(d.time_limit_s.is_finite() && d.time_limit_s > 0.0) {
        return Err(err(
            "time_limit_s",
            format!(
                "is {}, expected a positive number of seconds",
                d.time_limit_s
            ),
        ));
    }
    let log = toml_string(d.log);
    let mut text = format!(
        "# Derived from the actuator limits of {}, over the range of every\n\
         # observation in {} widened by {:.0} % on each side.\n\
         # Re-check: gpo verify bounds --model controller/model.json --spec spec.toml\n\
         [options]\ntime_limit_s = {:?}\n",
        d.task,
        d.log,
        d.margin * 100.0,
        d.time_limit_s
    );
    for (i, (lo, hi)) in d.low.iter().zip(d.high).enumerate() {
        let (lo, hi) = (f64::from(*lo), f64::from(*hi));
        let _ = write!(
            text,
            "\n[[property]]\nname = \"action {i} within the actuator limits\"\naction = {i}\nlimits = [{lo:?}, {hi:?}]\nbox_from_log = {log}\nmargin = {:?}\n",
            d.margin
        );
        if d.saturation > 0.0 {
            let inset = d.saturation * (hi - lo);
            let _ = write!(
                text,
                "\n[[property]]\nname = \"action {i} at least {:.0} % of its range off the limits\"\naction = {i}\nlimits = [{:?}, {:?}]\nbox_from_log = {log}\nmargin = {:?}\nrequired = false\n",
                d.saturation * 100.0,
                lo + inset,
                hi - inset,
                d.margin
            );
        }
    }
    Ok(text)
}

/// One `[[property]]` table over an explicit observation (or window) box,
/// preceded by `why` as a comment: how `gpo pipeline` adds a task's
/// behavioural property (e.g. cart-pole's falling pole) to the limits.
pub fn box_property(
    name: &str,
    action: usize,
    limits: [f64; 2],
    obs: (&[f64], &[f64]),
    required: bool,
    why: &str,
) -> String {
    let mut text = String::from("\n");
    for line in why.lines() {
        let _ = writeln!(text, "# {line}");
    }
    let list = |v: &[f64]| {
        let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
        format!("[{}]", items.join(", "))
    };
    let _ = write!(
        text,
        "[[property]]\nname = {}\naction = {action}\nlimits = [{:?}, {:?}]\nobs_low = {}\nobs_high = {}\n",
        toml_string(name),
        limits[0],
        limits[1],
        list(obs.0),
        list(obs.1)
    );
    if !required {
        text.push_str("required = false\n");
    }
    text
}

/// A TOML basic string (quotes and backslashes escaped).
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_owned()).to_string()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn derivation<'a>(low: &'a [f32], high: &'a [f32], saturation: f64) -> Derivation<'a> {
        Derivation {
            task: "cartpole-hard",
            low,
            high,
            log: "rollout.mcap",
            margin: 0.1,
            saturation,
            time_limit_s: 30.0,
        }
    }

    #[test]
    fn limits_are_required_and_saturation_is_a_finding() {
        let text = actuator_spec(&derivation(&[-1.0, 0.0], &[1.0, 2.0], 0.05)).unwrap();
        let v: toml::Value = toml::from_str(&text).unwrap();
        let props = v["property"].as_array().unwrap();
        assert_eq!(props.len(), 4, "{text}");
        // Action 1: limits [0, 2]; the finding keeps 5 % of the range (0.1) off each.
        assert_eq!(
            props[2]["limits"].as_array().unwrap()[1].as_float(),
            Some(2.0)
        );
        let inset = props[3]["limits"].as_array().unwrap();
        assert!((inset[0].as_float().unwrap() - 0.1).abs() < 1e-12);
        assert!((inset[1].as_float().unwrap() - 1.9).abs() < 1e-12);
        assert!(props[0].get("required").is_none(), "required by default");
        assert_eq!(props[1]["required"].as_bool(), Some(false));
        assert_eq!(props[3]["box_from_log"].as_str(), Some("rollout.mcap"));
        assert_eq!(v["options"]["time_limit_s"].as_float(), Some(30.0));
    }

    #[test]
    fn zero_saturation_leaves_only_the_limits() {
        let text = actuator_spec(&derivation(&[-1.0], &[1.0], 0.0)).unwrap();
        let v: toml::Value = toml::from_str(&text).unwrap();
        assert_eq!(v["property"].as_array().unwrap().len(), 1);
    }

    #[test]
    fn meaningless_inputs_name_their_field() {
        let bad = [
            (derivation(&[-1.0], &[1.0, 2.0], 0.0), "limits"),
            (derivation(&[1.0], &[-1.0], 0.0), "limits[0]"),
            (derivation(&[-1.0], &[1.0], 0.5), "saturation"),
            (
                Derivation {
                    margin: f64::NAN,
                    ..derivation(&[-1.0], &[1.0], 0.0)
                },
                "margin",
            ),
        ];
        for (d, field) in bad {
            assert_eq!(actuator_spec(&d).unwrap_err().field, field);
        }
    }

    #[test]
    fn a_box_property_is_one_table_with_its_reason() {
        let text = actuator_spec(&derivation(&[-1.0], &[1.0], 0.0)).unwrap()
            + &box_property(
                "falls \"left\"",
                0,
                [-1.0, 0.0],
                (&[0.1, -0.2], &[0.2, 0.3]),
                false,
                "why\nnot",
            );
        let v: toml::Value = toml::from_str(&text).unwrap();
        let p = &v["property"][1];
        assert_eq!(p["name"].as_str(), Some("falls \"left\""));
        assert_eq!(p["obs_high"].as_array().unwrap().len(), 2);
        assert_eq!(p["required"].as_bool(), Some(false));
        assert!(text.contains("# why\n# not\n"), "{text}");
    }

    #[test]
    fn a_log_name_with_quotes_stays_one_toml_string() {
        let d = Derivation {
            log: "my \"run\".mcap",
            ..derivation(&[-1.0], &[1.0], 0.0)
        };
        let v: toml::Value = toml::from_str(&actuator_spec(&d).unwrap()).unwrap();
        assert_eq!(
            v["property"][0]["box_from_log"].as_str(),
            Some("my \"run\".mcap")
        );
    }
}
