//! Configuration as TOML: a document's keys merged over the defaults, and the defaults printed as a commented document.

use super::{Learner, TrainConfig, DEFAULT_ALGO, DEFAULT_TASK, MEMORY_NET_DOCS, TRAIN_CONFIG_DOCS};
use crate::algo::Algo;
use crate::TrainError;

/// A TOML value on one line (tables inline), as `key = value` takes it.
fn inline(v: &toml::Value) -> String {
    match v {
        toml::Value::Table(t) => {
            let parts: Vec<String> = t
                .iter()
                .map(|(k, v)| format!("{k} = {}", inline(v)))
                .collect();
            format!("{{ {} }}", parts.join(", "))
        }
        toml::Value::Array(a) => {
            let parts: Vec<String> = a.iter().map(inline).collect();
            format!("[{}]", parts.join(", "))
        }
        other => other.to_string(),
    }
}

/// Greedy word wrap at `width` characters.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split_whitespace() {
        let last = lines.last_mut().map_or(0, |l| l.chars().count());
        if last > 0 && last + 1 + word.chars().count() > width {
            lines.push(String::new());
        }
        if let Some(l) = lines.last_mut() {
            if !l.is_empty() {
                l.push(' ');
            }
            l.push_str(word);
        }
    }
    lines
}

impl TrainConfig {
    /// `base` with the keys of a TOML document replacing its fields; an
    /// unknown key or a wrongly typed value is an error that names it.
    pub fn with_toml(
        base: &TrainConfig,
        text: &str,
        path: &str,
    ) -> Result<TrainConfig, TrainError> {
        let err = |message: String| TrainError::Config {
            path: path.to_owned(),
            message,
        };
        let overrides: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        let mut merged = toml::Table::try_from(base).map_err(|e| err(e.to_string()))?;
        let given = |key: &str| overrides.contains_key(key);
        let (learner_given, memory_given, shared_given, history_given) = (
            given("learner"),
            given("memory"),
            given("shared"),
            given("history"),
        );
        for (k, v) in overrides {
            merged.insert(k, v);
        }
        let mut cfg: TrainConfig = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        // One key switches the learner: `learner` alone brings (or drops)
        // the sizes of a GRU (or a default's window) as `set_learner` does,
        // keeping what the document says of `shared` and `history` (so a
        // contradiction it states is reported); `memory` alone, as
        // written before `learner` existed, still means a GRU learner. A GRU
        // learner cannot share the guider's network, so `shared` follows
        // unless given.
        if learner_given && !memory_given {
            let (shared, history) = (cfg.shared, cfg.history);
            cfg.set_learner(cfg.learner_kind(), None);
            if history_given {
                cfg.history = history;
            }
            if shared_given {
                cfg.shared = shared;
            }
        }
        if memory_given && !learner_given {
            cfg.learner = Some(Learner::Gru);
        }
        // A default's window goes with a learner that has none, unless the
        // document sets it (a contradiction it states is reported).
        if !history_given && cfg.learner_kind() != Learner::History {
            cfg.history = None;
        }
        if memory_given && cfg.learner_kind() == Learner::Gru && !shared_given {
            cfg.shared = false;
        }
        cfg.validate()
            .map_err(|problem| TrainError::InvalidConfig {
                path: path.to_owned(),
                problem,
            })?;
        Ok(cfg)
    }

    /// The configuration a run starts from: the defaults of its task and
    /// algorithm, then the keys of the TOML document `file` (`(text, path)`),
    /// then `task`/`algo` given on the command line. The task and algorithm
    /// come from the command line if given, else from the document's `task`
    /// and `algo` keys, else `tigerdoor-alt` and `gpo-penalty` (so the
    /// defaults a document overrides are those of the task it names).
    ///
    /// ```
    /// use gpo_train::algo::Algo;
    /// use gpo_train::config::TrainConfig;
    /// let text = "task = \"cartpole-hard\"\nlr = 1e-4\n";
    /// let cfg = TrainConfig::resolve(Some((text, "my.toml")), None, Some(Algo::Ppo)).unwrap();
    /// assert_eq!((cfg.task.as_str(), cfg.algo, cfg.lr), ("cartpole-hard", Algo::Ppo, 1e-4));
    /// // Everything else is cartpole-hard's default, printable as a commented file.
    /// assert_eq!(cfg.num_envs, TrainConfig::defaults("cartpole-hard", Algo::Ppo).num_envs);
    /// assert!(cfg.to_commented_toml().unwrap().contains("# Discount γ.\ngamma = 0.99\n"));
    /// let typo = TrainConfig::resolve(Some(("lr_rate = 1.0", "my.toml")), None, None);
    /// assert!(typo.unwrap_err().to_string().contains("lr_rate"));
    /// ```
    pub fn resolve(
        file: Option<(&str, &str)>,
        task: Option<&str>,
        algo: Option<Algo>,
    ) -> Result<TrainConfig, TrainError> {
        Self::resolve_or(file, task, algo, (DEFAULT_TASK, DEFAULT_ALGO))
    }

    /// [`TrainConfig::resolve`] with another fallback `(task, algo)` for
    /// when neither the command line nor the document names them (`gpo
    /// pipeline` falls back to cartpole-hard and gpo-clip).
    pub fn resolve_or(
        file: Option<(&str, &str)>,
        task: Option<&str>,
        algo: Option<Algo>,
        fallback: (&str, Algo),
    ) -> Result<TrainConfig, TrainError> {
        let (default_task, default_algo) = fallback;
        let Some((text, path)) = file else {
            let cfg = Self::defaults(task.unwrap_or(default_task), algo.unwrap_or(default_algo));
            return Ok(cfg);
        };
        let err = |message: String| TrainError::Config {
            path: path.to_owned(),
            message,
        };
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err(e.to_string()))?;
        let task = match (task, table.get("task")) {
            (Some(t), _) => t.to_owned(),
            (None, Some(v)) => v
                .as_str()
                .ok_or_else(|| err(format!("task = {v}: expected a task name (`gpo tasks`)")))?
                .to_owned(),
            (None, None) => default_task.to_owned(),
        };
        let algo = match (algo, table.get("algo")) {
            (Some(a), _) => a,
            (None, Some(v)) => v.as_str().and_then(Algo::parse).ok_or_else(|| {
                err(format!(
                    "algo = {v}: not an algorithm; one of {}",
                    Algo::ALL.map(|a| a.name()).join(", ")
                ))
            })?,
            (None, None) => default_algo,
        };
        let mut cfg = Self::with_toml(&Self::defaults(&task, algo), text, path)?;
        cfg.task = task;
        cfg.algo = algo;
        cfg.validate()
            .map_err(|problem| TrainError::InvalidConfig {
                path: path.to_owned(),
                problem,
            })?;
        Ok(cfg)
    }

    /// This configuration as a TOML document that [`TrainConfig::with_toml`]
    /// reads back to `self`, every key preceded by its documentation
    /// (`gpo config --print-default`). Optional keys that are unset are
    /// shown commented out, with an example value.
    pub fn to_commented_toml(&self) -> Result<String, TrainError> {
        let err = |message: String| TrainError::Config {
            path: "<default config>".into(),
            message,
        };
        let table = toml::Table::try_from(self).map_err(|e| err(e.to_string()))?;
        let mut out = format!(
            "# gpo train --config FILE: the defaults for task {:?} and algorithm {:?}.\n\
             # Every key is optional: a key left out keeps the default of the task and\n\
             # algorithm the run uses, and an unknown key is an error that names it.\n\
             # `gpo config --print-default --task T --algo A` prints another pair's defaults.\n",
            self.task,
            self.algo.name()
        );
        for (key, doc) in TRAIN_CONFIG_DOCS {
            out.push('\n');
            for line in wrap(doc, 76) {
                out.push_str("# ");
                out.push_str(&line);
                out.push('\n');
            }
            match table.get(*key) {
                Some(v) => out.push_str(&format!("{key} = {}\n", inline(v))),
                None => {
                    let example = match *key {
                        "noise" => "0.2".to_owned(),
                        "history" => super::DEFAULT_HISTORY.to_string(),
                        "teacher" => "\"runs/teacher/checkpoint.json\"".to_owned(),
                        "memory" => {
                            let fields: Vec<&str> =
                                MEMORY_NET_DOCS.iter().map(|(k, _)| *k).collect();
                            debug_assert_eq!(fields, ["encoder", "gru", "head"]);
                            "{ encoder = [64], gru = 64, head = [64] }".to_owned()
                        }
                        _ => "…".to_owned(),
                    };
                    out.push_str(&format!("# {key} = {example}    (unset)\n"));
                }
            }
        }
        Ok(out)
    }
}
