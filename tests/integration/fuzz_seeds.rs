//! The fuzz targets' regression seeds (`fuzz/seeds/`, written by `fuzz/make_seeds.py`) as ordinary tests: each hostile input gives the error that names it, each fixture reads.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::{Path, PathBuf};

use gpo_export::model::Model;
use gpo_verify::log::{read_log_bytes, LogError, ReadOptions};

fn seeds(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = support::root().join("fuzz/seeds").join(target);
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p: PathBuf = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn mcap_seeds_read_or_fail_by_name() {
    let want: [(&str, Option<&str>); 7] = [
        ("channel-after-messages.mcap", Some("channel[1]")),
        ("duplicate-step.mcap", Some("message[4]")),
        ("good-unchunked.mcap", None),
        ("huge-string-length.mcap", Some("topic needs")),
        ("lost-step.mcap", Some("steps 2..3 are missing")),
        ("run.mcap", None),
        ("undefined-channel.mcap", Some("channel[7]")),
    ];
    let got = seeds("mcap_log");
    assert_eq!(
        got.len(),
        want.len(),
        "{:?}",
        got.iter().map(|g| &g.0).collect::<Vec<_>>()
    );
    for ((name, bytes), (wname, wmsg)) in got.iter().zip(want) {
        assert_eq!(name, wname);
        let p = read_log_bytes(bytes, Path::new(name), ReadOptions::default());
        match (wmsg, &p.error) {
            (None, None) => assert!(!p.steps.is_empty(), "{name}"),
            (Some(m), Some(e @ (LogError::Format { .. } | LogError::Corrupt { .. }))) => {
                assert!(e.to_string().contains(m), "{name}: {e}")
            }
            (w, e) => panic!("{name}: wanted {w:?}, got {e:?}"),
        }
    }
}

#[test]
fn text_seeds_fail_by_name() {
    for (name, bytes) in seeds("config_toml") {
        let text = String::from_utf8(bytes).unwrap();
        let r = gpo_train::config::TrainConfig::resolve(Some((&text, &name)), None, None);
        match name
            .strip_prefix("regress-")
            .and_then(|n| n.strip_suffix(".toml"))
        {
            Some(key) => {
                let e = r.unwrap_err().to_string();
                assert!(e.contains(&format!("{key} = ")), "{name}: {e}");
            }
            None => {
                r.unwrap();
            }
        }
    }
    let model = Model::load(&support::fixture("golden/mlp/model.json")).unwrap();
    for (name, bytes) in seeds("spec_toml") {
        let text = String::from_utf8(bytes).unwrap();
        let r = gpo_verify::bounds::spec::parse(&text, Path::new(&name), &model);
        match name.as_str() {
            "empty-methods.toml" => assert!(r
                .unwrap_err()
                .to_string()
                .contains("options.methods: is empty")),
            "empty-case.toml" => assert!(r
                .unwrap_err()
                .to_string()
                .contains("query[0].case: is empty")),
            _ => {
                r.unwrap();
            }
        }
    }
    for (name, bytes) in seeds("vnnlib") {
        let text = String::from_utf8(bytes).unwrap();
        let r = gpo_verify::bounds::vnnlib::parse(&text, Path::new(&name), &model, "q".into());
        if name == "deep-nesting.vnnlib" {
            assert!(r.unwrap_err().to_string().contains("nest deeper than 256"));
        } else if name == "box.vnnlib" {
            r.unwrap();
        }
    }
    for (name, bytes) in seeds("checkpoint") {
        if name == "tigerdoor-train.json" {
            gpo_train::checkpoint::Checkpoint::from_bytes(&bytes, Path::new(&name)).unwrap();
        }
        gpo_export::freeze::freeze_bytes(&bytes, Path::new(&name)).unwrap();
    }
}
