//! `.nnet` import: the text format of ACAS Xu and Reluplex/Marabou benchmarks → `model.json`.
//!
//! Layout (comma-separated, `//` comment lines first): `layers, inputs,
//! outputs, widest`; the `layers + 1` sizes; an unused flag; input minima;
//! input maxima; `inputs + 1` means; `inputs + 1` ranges (the last of each is
//! the output's); then per layer its weight rows (`[out][in]`) and its biases,
//! one per line. Hidden layers are ReLU, the last is linear. The input
//! normalisation `(x − mean)/range` becomes a `normalize` layer (multiplying by
//! the f32 reciprocal of the range), the output's `y·range + mean` a diagonal
//! dense layer, which is exact. The format clamps inputs to `[min, max]`
//! before normalising; a model does not, so that box is returned for the spec
//! instead (verification stays inside it). Both scalings are recorded in the
//! model's `normalisation`, so that a property in the benchmark's normalised
//! units can be posed on the network without them ([`Model::normalised`]).

use std::path::Path;

use crate::model::{ActionHead, Model, Normalisation, Provenance};
use crate::network::Layer;
use crate::onnx::ImportError;

/// The input box a `.nnet` file states.
#[derive(Debug, Clone, PartialEq)]
pub struct NnetBox {
    /// Input minima, raw units.
    pub low: Vec<f32>,
    /// Input maxima, raw units.
    pub high: Vec<f32>,
}

/// Reads a `.nnet` file into a model with an identity head.
pub fn import_file(path: &Path) -> Result<(Model, NnetBox), ImportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let sha = crate::document::sha256_hex(text.as_bytes());
    parse(&text, path, &sha)
}

/// Parses `.nnet` text; `path` is for messages, `sha256` for provenance.
pub fn parse(text: &str, path: &Path, sha256: &str) -> Result<(Model, NnetBox), ImportError> {
    let err = |line: usize, reason: String| ImportError::Nnet {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with("//"));
    let mut last_line = 0;
    let mut row = |want: Option<usize>, what: &str| -> Result<(usize, Vec<f64>), ImportError> {
        let (n, l) = lines.next().ok_or_else(|| {
            err(
                last_line + 1,
                format!("the file ends where {what} should be"),
            )
        })?;
        last_line = n;
        let v: Vec<f64> = l
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| err(n, format!("{what}: {s:?} is not a number")))
            })
            .collect::<Result<_, _>>()?;
        if let Some(k) = want {
            if v.len() < k {
                return Err(err(n, format!("{what}: {} values, expected {k}", v.len())));
            }
        }
        if let Some(j) = v.iter().position(|x| !x.is_finite()) {
            return Err(err(n, format!("{what}: value {j} is {}", v[j])));
        }
        Ok((n, v))
    };
    let (n, head) = row(Some(4), "the header (layers, inputs, outputs, widest)")?;
    let count = |x: f64, what: &str| -> Result<usize, ImportError> {
        if x >= 1.0 && x.fract() == 0.0 && x < 1e7 {
            Ok(x as usize)
        } else {
            Err(err(
                n,
                format!("{what} is {x}, expected a positive whole number"),
            ))
        }
    };
    let layers = count(head[0], "the layer count")?;
    let inputs = count(head[1], "the input count")?;
    let outputs = count(head[2], "the output count")?;
    let (n, sizes) = row(Some(layers + 1), "the layer sizes")?;
    let sizes: Vec<usize> = sizes[..layers + 1]
        .iter()
        .map(|s| count(*s, "a layer size"))
        .collect::<Result<_, _>>()?;
    if sizes[0] != inputs || sizes[layers] != outputs {
        return Err(err(
            n,
            format!(
                "layer sizes {sizes:?} do not start with the {inputs} inputs and end with the {outputs} outputs"
            ),
        ));
    }
    row(None, "the symmetric flag")?;
    let (_, min) = row(Some(inputs), "the input minima")?;
    let (_, max) = row(Some(inputs), "the input maxima")?;
    let (_, mean) = row(Some(inputs + 1), "the means")?;
    let (n_range, range) = row(Some(inputs + 1), "the ranges")?;
    if let Some(j) = range[..=inputs].iter().position(|r| *r == 0.0) {
        return Err(err(n_range, format!("range {j} is 0")));
    }
    let f = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<f32>>();
    let mut net = vec![Layer::Normalize {
        mean: f(&mean[..inputs]),
        inv_std: range[..inputs].iter().map(|r| 1.0 / *r as f32).collect(),
        clip: None,
    }];
    for k in 0..layers {
        let (cols, rows) = (sizes[k], sizes[k + 1]);
        let mut weight = Vec::new();
        for r in 0..rows {
            let (_, w) = row(Some(cols), &format!("layer {k} weight row {r}"))?;
            weight.push(f(&w[..cols]));
        }
        let mut bias = Vec::new();
        for r in 0..rows {
            let (_, b) = row(Some(1), &format!("layer {k} bias {r}"))?;
            bias.push(b[0] as f32);
        }
        net.push(Layer::Dense { weight, bias });
        if k + 1 < layers {
            net.push(Layer::Relu);
        }
    }
    let (out_mean, out_range) = (mean[inputs] as f32, range[inputs] as f32);
    if out_mean != 0.0 || out_range != 1.0 {
        net.push(Layer::Dense {
            weight: (0..outputs)
                .map(|i| {
                    (0..outputs)
                        .map(|j| if i == j { out_range } else { 0.0 })
                        .collect()
                })
                .collect(),
            bias: vec![out_mean; outputs],
        });
    }
    let mut model = Model::new(
        Provenance {
            checkpoint_sha256: sha256.into(),
            task: "imported".into(),
            algo: "nnet".into(),
            seed: 0,
            env_steps: 0,
        },
        inputs,
        net,
        ActionHead::Identity { outputs },
    );
    // What was folded in, so a property's units are a stated choice.
    model.normalisation = Some(Normalisation {
        input_mean: f(&mean[..inputs]),
        input_range: f(&range[..inputs]),
        output_mean: out_mean,
        output_range: out_range,
    });
    model.validate().map_err(|source| ImportError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((
        model,
        NnetBox {
            low: f(&min[..inputs]),
            high: f(&max[..inputs]),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interp::{Action, Interpreter};

    // 2 inputs → 2 ReLU → 1 output, by hand.
    const SMALL: &str = "// a test network\n\
        2,2,1,2,\n2,2,1,\n0,\n-1.0,-2.0,\n1.0,2.0,\n0.5,0.0,1.0,\n2.0,4.0,3.0,\n\
        1.0,-1.0,\n0.5,0.5,\n0.0,\n-0.25,\n2.0,1.0,\n0.5,\n";

    #[test]
    fn small_network_matches_a_hand_computation() {
        let (m, b) = parse(SMALL, Path::new("t.nnet"), "00").unwrap();
        assert_eq!(b.low, vec![-1.0, -2.0]);
        let mut it = Interpreter::new(&m).unwrap();
        // x = (1.5, 2): normalised ((1.5−0.5)/2, 2/4) = (0.5, 0.5);
        // hidden relu(0.5−0.5+0, 0.25+0.25−0.25) = (0, 0.25);
        // out 2·0 + 0.25 + 0.5 = 0.75, denormalised 0.75·3 + 1 = 3.25.
        let Action::Continuous(y) = it.act(&[1.5, 2.0]).unwrap() else {
            panic!()
        };
        assert_eq!(y, vec![3.25]);
    }

    proptest::proptest! {
        /// Damaged files are errors, never panics.
        #[test]
        fn damaged_files_never_panic(cut in 0usize..200, at in 0usize..200, c in proptest::char::range(' ', '~')) {
            let mut text: Vec<char> = SMALL.chars().collect();
            let n = text.len();
            text[at % n] = c;
            text.truncate(cut.max(1).min(n));
            let text: String = text.into_iter().collect();
            let _ = parse(&text, Path::new("t.nnet"), "00");
        }
    }

    #[test]
    fn malformed_files_name_the_line() {
        let bad = SMALL.replace("0.5,0.5,\n", "0.5,x,\n");
        let e = parse(&bad, Path::new("t.nnet"), "00")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.nnet: line 10") && e.contains("\"x\""), "{e}");
        let short = &SMALL[..SMALL.len() - 5];
        let e = parse(short, Path::new("t.nnet"), "00")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends where layer 1"), "{e}");
        let zero = SMALL.replace("2.0,4.0,3.0", "2.0,0,3.0");
        let e = parse(&zero, Path::new("t.nnet"), "00")
            .unwrap_err()
            .to_string();
        assert!(e.contains("range 1 is 0"), "{e}");
    }
}
