//! VNNLIB properties (VNN-COMP's SMT-LIB subset) → a [`Query`].
//!
//! Reads `(declare-const X_i Real)` / `(declare-const Y_j Real)` and
//! `(assert F)` where `F` is built from `and`, `or` and the comparisons
//! `<=`, `>=`, `<`, `>`, `=` between linear terms (numbers, `X_i`, `Y_j`,
//! `+`, `-`, `*` by a number). The assertions together describe the unsafe
//! set; they are put in disjunctive normal form, and each disjunct becomes a
//! [`Case`]: its single-variable `X` bounds (intersected with the top-level
//! ones) form the box, its `Y` comparisons the clause. `X_i` is observation
//! `i` of the model, `Y_j` output `j` (see [`super::query`]). Comparisons that
//! couple several inputs, or inputs with outputs, are refused by name.

use std::path::{Path, PathBuf};

use gpo_export::model::Model;

use super::query::{output_dim, Case, Ineq, Query};

/// A property file that cannot be used, naming the file, the place and the value.
#[derive(Debug, thiserror::Error)]
#[error("{}: {location}: {reason}", path.display())]
pub struct VnnlibError {
    /// The file.
    pub path: PathBuf,
    /// E.g. `line 12` or `assertion 3`.
    pub location: String,
    /// What is wrong.
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq)]
enum Sexp {
    Atom(String, usize),
    List(Vec<Sexp>, usize),
}

impl Sexp {
    fn line(&self) -> usize {
        match self {
            Sexp::Atom(_, l) | Sexp::List(_, l) => *l,
        }
    }
}

/// Deepest nesting of parentheses accepted. VNN-COMP's files nest a few
/// levels (`(assert (or (and (<= …) …) …))`); the bound keeps the
/// recursive formula walk and the tree's drop far from the stack's limit.
pub const MAX_DEPTH: usize = 256;

/// Tokens into s-expressions, iteratively (one stack of open lists).
fn parse_sexps(text: &str) -> Result<Vec<Sexp>, (usize, String)> {
    let mut stack: Vec<(Vec<Sexp>, usize)> = vec![(Vec::new(), 1)];
    let mut line = 1;
    let mut atom = String::new();
    let flush = |atom: &mut String, stack: &mut Vec<(Vec<Sexp>, usize)>, line: usize| {
        if !atom.is_empty() {
            if let Some(top) = stack.last_mut() {
                top.0.push(Sexp::Atom(std::mem::take(atom), line));
            }
        }
    };
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            ';' => {
                flush(&mut atom, &mut stack, line);
                for d in chars.by_ref() {
                    if d == '\n' {
                        line += 1;
                        break;
                    }
                }
            }
            '(' => {
                flush(&mut atom, &mut stack, line);
                if stack.len() > MAX_DEPTH {
                    return Err((
                        line,
                        format!("parentheses nest deeper than {MAX_DEPTH} levels"),
                    ));
                }
                stack.push((Vec::new(), line));
            }
            ')' => {
                flush(&mut atom, &mut stack, line);
                let (items, l) = stack.pop().ok_or((line, "unbalanced ')'".to_string()))?;
                match stack.last_mut() {
                    Some(top) => top.0.push(Sexp::List(items, l)),
                    None => return Err((line, "unbalanced ')'".into())),
                }
            }
            c if c.is_whitespace() => {
                flush(&mut atom, &mut stack, line);
                if c == '\n' {
                    line += 1;
                }
            }
            c => atom.push(c),
        }
    }
    flush(&mut atom, &mut stack, line);
    if stack.len() != 1 {
        let open = stack.last().map_or(line, |s| s.1);
        return Err((open, "this '(' is never closed".into()));
    }
    Ok(stack.pop().map(|s| s.0).unwrap_or_default())
}

/// A linear form over the inputs and outputs: `Σ x·X + Σ y·Y + c`.
#[derive(Debug, Clone, PartialEq)]
struct Lin {
    x: Vec<f64>,
    y: Vec<f64>,
    c: f64,
}

impl Lin {
    fn zero(nx: usize, ny: usize) -> Lin {
        Lin {
            x: vec![0.0; nx],
            y: vec![0.0; ny],
            c: 0.0,
        }
    }
    fn scale(mut self, k: f64) -> Lin {
        self.x.iter_mut().for_each(|v| *v *= k);
        self.y.iter_mut().for_each(|v| *v *= k);
        self.c *= k;
        self
    }
    fn add(mut self, o: &Lin) -> Lin {
        self.x.iter_mut().zip(&o.x).for_each(|(a, b)| *a += b);
        self.y.iter_mut().zip(&o.y).for_each(|(a, b)| *a += b);
        self.c += o.c;
        self
    }
    fn is_const(&self) -> bool {
        self.x.iter().chain(&self.y).all(|v| *v == 0.0)
    }
}

/// `lin ≤ 0` (or `< 0`).
#[derive(Debug, Clone, PartialEq)]
struct Atom {
    lin: Lin,
    strict: bool,
}

/// Disjunctive normal form: a list of conjunctions.
type Dnf = Vec<Vec<Atom>>;

const MAX_CASES: usize = 100_000;
/// Most comparisons in the disjunctive normal form, over all its cases.
const MAX_ATOMS: usize = 2_000_000;

struct Parser<'a> {
    path: &'a Path,
    nx: usize,
    ny: usize,
    declared_x: Vec<bool>,
    declared_y: Vec<bool>,
}

impl Parser<'_> {
    fn err(&self, line: usize, reason: impl Into<String>) -> VnnlibError {
        VnnlibError {
            path: self.path.to_path_buf(),
            location: format!("line {line}"),
            reason: reason.into(),
        }
    }

    fn var(&self, name: &str, line: usize) -> Result<Option<(bool, usize)>, VnnlibError> {
        let (is_x, rest) = match name.split_at_checked(2) {
            Some(("X_", r)) => (true, r),
            Some(("Y_", r)) => (false, r),
            _ => return Ok(None),
        };
        let i: usize = rest
            .parse()
            .map_err(|_| self.err(line, format!("{name:?} is not X_i or Y_j")))?;
        let (n, declared, what) = if is_x {
            (self.nx, &self.declared_x, "inputs (observations)")
        } else {
            (self.ny, &self.declared_y, "outputs")
        };
        if i >= n {
            return Err(self.err(
                line,
                format!("{name} is out of range: the model has {n} {what}"),
            ));
        }
        if !declared[i] {
            return Err(self.err(line, format!("{name} is used before its declare-const")));
        }
        Ok(Some((is_x, i)))
    }

    fn term(&self, e: &Sexp) -> Result<Lin, VnnlibError> {
        let mut l = Lin::zero(self.nx, self.ny);
        match e {
            Sexp::Atom(a, line) => {
                if let Some((is_x, i)) = self.var(a, *line)? {
                    if is_x {
                        l.x[i] = 1.0;
                    } else {
                        l.y[i] = 1.0;
                    }
                } else {
                    l.c = a
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            self.err(*line, format!("{a:?} is neither a number nor X_i/Y_j"))
                        })?;
                }
                Ok(l)
            }
            Sexp::List(items, line) => {
                let (op, args) = match items.split_first() {
                    Some((Sexp::Atom(op, _), args)) => (op.as_str(), args),
                    _ => return Err(self.err(*line, "an empty or malformed term")),
                };
                let terms: Vec<Lin> = args
                    .iter()
                    .map(|a| self.term(a))
                    .collect::<Result<_, _>>()?;
                match (op, terms.as_slice()) {
                    ("+", ts) if !ts.is_empty() => Ok(ts.iter().fold(l, |acc, t| acc.add(t))),
                    ("-", [t]) => Ok(t.clone().scale(-1.0)),
                    ("-", [first, rest @ ..]) if !rest.is_empty() => Ok(rest
                        .iter()
                        .fold(first.clone(), |acc, t| acc.add(&t.clone().scale(-1.0)))),
                    ("*", [a, b]) if a.is_const() => Ok(b.clone().scale(a.c)),
                    ("*", [a, b]) if b.is_const() => Ok(a.clone().scale(b.c)),
                    ("*", _) => Err(self.err(*line, "a product of two variables is not linear")),
                    _ => Err(self.err(*line, format!("({op} …) is not a supported term (numbers, X_i, Y_j, +, -, * by a number)"))),
                }
            }
        }
    }

    /// `a ∧ b` in disjunctive normal form (every pair of disjuncts), within
    /// [`MAX_CASES`] and [`MAX_ATOMS`]. A one-disjunct `b` (an assertion
    /// that is a plain conjunction, the common case) is appended in place,
    /// so `n` such assertions take time linear in `n`.
    fn conjoin(&self, mut a: Dnf, mut b: Dnf, line: usize) -> Result<Dnf, VnnlibError> {
        if a.len().saturating_mul(b.len()) > MAX_CASES {
            return Err(self.err(
                line,
                format!("the disjunctive normal form exceeds {MAX_CASES} cases"),
            ));
        }
        let atoms = |d: &Dnf| d.iter().map(Vec::len).sum::<usize>();
        let total = atoms(&a)
            .saturating_mul(b.len())
            .saturating_add(atoms(&b).saturating_mul(a.len()));
        if total > MAX_ATOMS {
            return Err(self.err(
                line,
                format!("the disjunctive normal form exceeds {MAX_ATOMS} comparisons"),
            ));
        }
        if b.len() == 1 {
            let e = b.pop().unwrap_or_default();
            for c in &mut a {
                c.extend(e.iter().cloned());
            }
            return Ok(a);
        }
        Ok(a.iter()
            .flat_map(|c| b.iter().map(move |e| c.iter().chain(e).cloned().collect()))
            .collect())
    }

    fn formula(&self, e: &Sexp) -> Result<Dnf, VnnlibError> {
        let Sexp::List(items, line) = e else {
            return Err(self.err(e.line(), "expected a comparison, (and …) or (or …)"));
        };
        let (op, args) = match items.split_first() {
            Some((Sexp::Atom(op, _), args)) => (op.as_str(), args),
            _ => return Err(self.err(*line, "an empty or malformed formula")),
        };
        match op {
            "and" => {
                let mut acc: Dnf = vec![vec![]];
                for a in args {
                    acc = self.conjoin(acc, self.formula(a)?, *line)?;
                }
                Ok(acc)
            }
            "or" => {
                let mut acc = Vec::new();
                for a in args {
                    acc.extend(self.formula(a)?);
                    if acc.len() > MAX_CASES {
                        return Err(self.err(
                            *line,
                            format!("the disjunctive normal form exceeds {MAX_CASES} cases"),
                        ));
                    }
                }
                Ok(acc)
            }
            "<=" | ">=" | "<" | ">" | "=" => {
                let [l, r] = args else {
                    return Err(self.err(*line, format!("({op} …) needs two terms")));
                };
                let (l, r) = (self.term(l)?, self.term(r)?);
                let le = l.clone().add(&r.clone().scale(-1.0)); // l − r
                let ge = le.clone().scale(-1.0);
                Ok(vec![match op {
                    "<=" => vec![Atom {
                        lin: le,
                        strict: false,
                    }],
                    "<" => vec![Atom {
                        lin: le,
                        strict: true,
                    }],
                    ">=" => vec![Atom {
                        lin: ge,
                        strict: false,
                    }],
                    ">" => vec![Atom {
                        lin: ge,
                        strict: true,
                    }],
                    _ => vec![
                        Atom {
                            lin: le,
                            strict: false,
                        },
                        Atom {
                            lin: ge,
                            strict: false,
                        },
                    ],
                }])
            }
            other => Err(self.err(
                *line,
                format!("({other} …) is not supported (and, or, <=, >=, <, >, =)"),
            )),
        }
    }
}

/// The units a property's `X` and `Y` are written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// The model's own: raw observations in, the head's input out.
    Raw,
    /// A benchmark's normalised units, undone by the model's recorded
    /// `normalisation` (VNN-COMP's ACAS Xu properties are written in these).
    Normalised,
}

/// The model a property in `units` is about: `model` itself in raw units,
/// the network without its folded normalisation ([`Model::normalised`]) in
/// normalised units. With a normalisation recorded and no `units` given it
/// refuses to guess, and it refuses normalised units for a model that has
/// none recorded.
pub fn model_in_units(
    model: &Model,
    units: Option<Units>,
    property: &Path,
) -> Result<Model, VnnlibError> {
    let err = |reason: String| VnnlibError {
        path: property.to_path_buf(),
        location: "(units)".into(),
        reason,
    };
    match (units, model.normalised()) {
        (Some(Units::Raw), _) | (None, None) => Ok(model.clone()),
        (Some(Units::Normalised), Some(m)) => Ok(m),
        (None, Some(_)) => Err(err(
            "the model has its benchmark's normalisation folded in (model.json `normalisation`, \
             from `gpo import nnet`), and VNNLIB properties such as VNN-COMP's ACAS Xu are written \
             in the normalised units: say which these are, --units normalised or --units raw"
                .into(),
        )),
        (Some(Units::Normalised), None) => Err(err(
            "--units normalised, but the model records no normalisation to undo \
             (only `gpo import nnet` records one): use --units raw"
                .into(),
        )),
    }
}

/// Reads `path` for `model`.
pub fn load(path: &Path, model: &Model) -> Result<Query, VnnlibError> {
    let text = std::fs::read_to_string(path).map_err(|e| VnnlibError {
        path: path.to_path_buf(),
        location: "(file)".into(),
        reason: e.to_string(),
    })?;
    let name = path
        .file_stem()
        .map_or("vnnlib".into(), |s| s.to_string_lossy().into_owned());
    parse(&text, path, model, name)
}

/// Parses VNNLIB text for `model`; `path` is for messages.
pub fn parse(text: &str, path: &Path, model: &Model, name: String) -> Result<Query, VnnlibError> {
    let mut p = Parser {
        path,
        nx: model.obs_dim,
        ny: output_dim(&model.head),
        declared_x: vec![false; model.obs_dim],
        declared_y: vec![false; output_dim(&model.head)],
    };
    let sexps = parse_sexps(text).map_err(|(l, r)| p.err(l, r))?;
    let mut dnf: Dnf = vec![vec![]];
    for e in &sexps {
        let Sexp::List(items, line) = e else {
            return Err(p.err(e.line(), "expected (declare-const …) or (assert …)"));
        };
        match items.as_slice() {
            [Sexp::Atom(d, _), Sexp::Atom(v, _), Sexp::Atom(ty, _)] if d == "declare-const" => {
                if ty != "Real" {
                    return Err(p.err(*line, format!("{v} has sort {ty}; only Real is supported")));
                }
                let (is_x, rest) = match v.split_at_checked(2) {
                    Some(("X_", r)) => (true, r),
                    Some(("Y_", r)) => (false, r),
                    _ => {
                        return Err(p.err(
                            *line,
                            format!("{v:?}: variables are X_i (inputs) and Y_j (outputs)"),
                        ))
                    }
                };
                let i: usize = rest
                    .parse()
                    .map_err(|_| p.err(*line, format!("{v:?} has no index")))?;
                let (n, what) = if is_x {
                    (p.nx, "observations")
                } else {
                    (p.ny, "outputs")
                };
                if i >= n {
                    return Err(p.err(
                        *line,
                        format!(
                            "{v} is declared, but the model has {n} {what} ({}_0 … {}_{})",
                            if is_x { "X" } else { "Y" },
                            if is_x { "X" } else { "Y" },
                            n - 1
                        ),
                    ));
                }
                if is_x {
                    p.declared_x[i] = true;
                } else {
                    p.declared_y[i] = true;
                }
            }
            [Sexp::Atom(a, _), f] if a == "assert" => {
                dnf = p.conjoin(dnf, p.formula(f)?, *line)?;
            }
            _ => {
                return Err(p.err(
                    *line,
                    "expected (declare-const NAME Real) or (assert FORMULA)",
                ))
            }
        }
    }
    if let Some(i) = p.declared_x.iter().position(|d| !d) {
        return Err(p.err(1, format!("X_{i} is never declared: the model has {} observations, and a property must bound all of them", p.nx)));
    }
    let mut cases = Vec::new();
    for (k, conj) in dnf.iter().enumerate() {
        let (mut lo, mut hi) = (vec![f64::NEG_INFINITY; p.nx], vec![f64::INFINITY; p.nx]);
        let mut clause = Vec::new();
        let mut empty = false;
        for atom in conj {
            let xs: Vec<usize> = (0..p.nx).filter(|i| atom.lin.x[*i] != 0.0).collect();
            let has_y = atom.lin.y.iter().any(|v| *v != 0.0);
            match (xs.as_slice(), has_y) {
                ([], false) => {
                    // A constant comparison: true or false on its own.
                    let holds = if atom.strict { atom.lin.c < 0.0 } else { atom.lin.c <= 0.0 };
                    empty |= !holds;
                }
                ([i], false) => {
                    // a·X_i + c ≤ 0.
                    // `+ 0.0` writes −0 as 0.
                    let (a, bound) = (atom.lin.x[*i], -atom.lin.c / atom.lin.x[*i] + 0.0);
                    if a > 0.0 {
                        hi[*i] = hi[*i].min(bound);
                    } else {
                        lo[*i] = lo[*i].max(bound);
                    }
                }
                ([], true) => clause.push(Ineq {
                    a: atom.lin.y.iter().map(|v| v + 0.0).collect(),
                    b: -atom.lin.c + 0.0,
                    strict: atom.strict,
                }),
                (_, false) => {
                    return Err(VnnlibError {
                        path: path.to_path_buf(),
                        location: format!("case {k}"),
                        reason: "a comparison couples several inputs; only boxes (one input per bound) are supported".into(),
                    })
                }
                (_, true) => {
                    return Err(VnnlibError {
                        path: path.to_path_buf(),
                        location: format!("case {k}"),
                        reason: "a comparison couples inputs with outputs; only input boxes and output constraints are supported".into(),
                    })
                }
            }
        }
        if let Some(i) = (0..p.nx).find(|i| !lo[*i].is_finite() || !hi[*i].is_finite()) {
            return Err(VnnlibError {
                path: path.to_path_buf(),
                location: format!("case {k}"),
                reason: format!(
                    "X_{i} has no {} bound: every input needs a finite box",
                    if lo[i].is_finite() { "upper" } else { "lower" }
                ),
            });
        }
        if empty || (0..p.nx).any(|i| lo[i] > hi[i]) {
            continue; // An empty case is unreachable.
        }
        cases.push(Case {
            obs_low: lo,
            obs_high: hi,
            clause,
        });
    }
    Ok(Query { name, cases })
}

/// The query as `spec.toml` `[[query]]` text (what `gpo import vnnlib` writes).
///
/// `units` (normalised) is written as the spec's top-level `units` key.
pub fn to_spec_toml(q: &Query, units: Option<Units>) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let header = match units {
        Some(Units::Normalised) => "units = \"normalised\"\n",
        Some(Units::Raw) => "units = \"raw\"\n",
        None => "",
    };
    let mut s = format!(
        "# The unsafe set of {:?}: `sat` if some case's box reaches its clause.\n{header}[[query]]\nname = {:?}\n",
        q.name, q.name
    );
    for c in &q.cases {
        s += &format!(
            "\n[[query.case]]\nobs_low = [{}]\nobs_high = [{}]\nclause = [\n",
            list(&c.obs_low),
            list(&c.obs_high)
        );
        for i in &c.clause {
            s += &format!(
                "  {{ a = [{}], b = {:?}, strict = {} }},\n",
                list(&i.a),
                i.b,
                i.strict
            );
        }
        s += "]\n";
    }
    s
}

/// VNN-COMP's result file: `sat` with the counterexample, `unsat`, or `unknown`.
pub fn result_text(answer: &super::query::Answer) -> String {
    use super::query::Answer;
    match answer {
        Answer::Sat { witness } => {
            let mut s = "sat\n(".to_string();
            let vals: Vec<String> = witness
                .obs
                .iter()
                .enumerate()
                // Exact decimals, so that X reads back inside the box in f64.
                .map(|(i, v)| format!("(X_{i} {:?})", f64::from(*v)))
                .chain(
                    witness
                        .y
                        .iter()
                        .enumerate()
                        .map(|(j, v)| format!("(Y_{j} {v:?})")),
                )
                .collect();
            s += &vals.join("\n ");
            s + ")\n"
        }
        Answer::Unsat { .. } => "unsat\n".into(),
        Answer::Unknown { .. } => "unknown\n".into(),
    }
}
