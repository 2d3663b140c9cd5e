//! Checkpoints are deterministic and resume bit-exactly; a process killed while saving leaves a whole checkpoint.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gpo_train::algo::Algo;
use gpo_train::checkpoint::Checkpoint;
use gpo_train::config::TrainConfig;
use gpo_train::trainer::Trainer;

fn config(algo: Algo, seed: u64, iterations: u64) -> TrainConfig {
    config_for("tigerdoor", algo, seed, iterations)
}

fn config_for(task: &str, algo: Algo, seed: u64, iterations: u64) -> TrainConfig {
    let mut c = TrainConfig::defaults(task, algo);
    c.seed = seed;
    c.num_envs = 8;
    c.unroll = 16;
    c.epochs = 2;
    c.minibatches = 2;
    c.eval_every = 2;
    c.eval_episodes = 16;
    c.total_steps = iterations * c.batch() as u64;
    c
}

fn run(cfg: TrainConfig, iterations: u64) -> Trainer {
    let mut t = Trainer::new(cfg).unwrap();
    for _ in 0..iterations {
        t.step();
    }
    t
}

#[test]
fn same_seed_gives_identical_checkpoint_bytes() {
    for algo in [Algo::GpoClip, Algo::GpoPenalty, Algo::AdvisorCo] {
        let a = run(config(algo, 3, 4), 4).checkpoint().to_bytes().unwrap();
        let b = run(config(algo, 3, 4), 4).checkpoint().to_bytes().unwrap();
        assert!(a == b, "{}: two runs with seed 3 differ", algo.name());
        let c = run(config(algo, 4, 4), 4).checkpoint().to_bytes().unwrap();
        assert!(a != c, "{}: the seed must matter", algo.name());
    }
}

#[test]
fn training_n_plus_m_equals_n_then_save_load_m() {
    let dir = tempfile::tempdir().unwrap();
    for algo in [Algo::GpoClip, Algo::GpoPenalty, Algo::Ppo] {
        let (n, m) = (3, 4);
        let straight = run(config(algo, 9, n + m), n + m)
            .checkpoint()
            .to_bytes()
            .unwrap();
        let path = dir.path().join(format!("{}.json", algo.name()));
        run(config(algo, 9, n + m), n)
            .checkpoint()
            .save(&path)
            .unwrap();
        let mut resumed = Trainer::resume(Checkpoint::load(&path).unwrap(), "ckpt").unwrap();
        for _ in 0..m {
            resumed.step();
        }
        let split = resumed.checkpoint().to_bytes().unwrap();
        assert!(
            straight == split,
            "{}: resuming changed the run",
            algo.name()
        );
    }
}

#[test]
fn rapier_runs_resume_bit_exactly_contacts_included() {
    let dir = tempfile::tempdir().unwrap();
    for task in ["cartpole-hard", "hopper-hard"] {
        let (n, m) = (2, 3);
        let cfg = || config_for(task, Algo::GpoClip, 4, n + m);
        let straight = run(cfg(), n + m).checkpoint().to_bytes().unwrap();
        let path = dir.path().join(format!("{task}.json"));
        run(cfg(), n).checkpoint().save(&path).unwrap();
        let mut resumed = Trainer::resume(Checkpoint::load(&path).unwrap(), "ckpt").unwrap();
        for _ in 0..m {
            resumed.step();
        }
        assert!(
            straight == resumed.checkpoint().to_bytes().unwrap(),
            "{task}: resuming changed the run"
        );
    }
}

#[test]
fn recurrent_runs_resume_bit_exactly_with_their_hidden_states() {
    // ppo: recurrent learner and critic; advisor-co: recurrent auxiliary
    // policy too; gpo-clip: recurrent learner beside a feed-forward guider.
    let dir = tempfile::tempdir().unwrap();
    for algo in [Algo::Ppo, Algo::AdvisorCo, Algo::GpoClip] {
        let (n, m) = (2, 3);
        let cfg = || {
            let mut c = config_for("repeat-previous-easy", algo, 5, n + m);
            c.memory = Some(gpo_train::config::MemoryNet {
                encoder: vec![8],
                gru: 8,
                head: vec![8],
            });
            c
        };
        let straight = run(cfg(), n + m).checkpoint();
        assert!(straight.state.memory.is_some(), "{}", algo.name());
        let path = dir.path().join(format!("{}-gru.json", algo.name()));
        let resumed = save_then_resume(cfg(), n, m, &path);
        assert!(
            straight.to_bytes().unwrap() == resumed.checkpoint().to_bytes().unwrap(),
            "{}: resuming a recurrent run changed it",
            algo.name()
        );
    }
}

#[test]
fn history_runs_resume_bit_exactly_with_their_windows() {
    // The windows of every environment are checkpointed with the envs: a
    // resumed run shows the learner the same stacked observations.
    let dir = tempfile::tempdir().unwrap();
    let (n, m) = (2, 3);
    let cfg = || {
        let mut c = config_for("cartpole-easy", Algo::GpoClip, 6, n + m);
        c.set_learner(gpo_train::config::Learner::History, Some(3));
        c
    };
    let straight = run(cfg(), n + m).checkpoint();
    assert_eq!(straight.view.policy.history, Some(3));
    assert_eq!(
        straight.view.task.obs_dim, 2,
        "the task is described per step"
    );
    let resumed = save_then_resume(cfg(), n, m, &dir.path().join("history.json"));
    assert!(
        straight.to_bytes().unwrap() == resumed.checkpoint().to_bytes().unwrap(),
        "resuming a history run changed it"
    );
}

/// `n` iterations of `cfg`, saved to `path`, loaded and run `m` more.
fn save_then_resume(cfg: TrainConfig, n: u64, m: u64, path: &Path) -> Trainer {
    run(cfg, n).checkpoint().save(path).unwrap();
    let mut resumed = Trainer::resume(Checkpoint::load(path).unwrap(), "ckpt").unwrap();
    for _ in 0..m {
        resumed.step();
    }
    resumed
}

/// Loads `path` if it exists; a file that exists but does not load is a torn write.
fn checkpoint_iteration(path: &Path, what: &str) -> Option<u64> {
    if !path.exists() {
        return None;
    }
    let c = Checkpoint::load(path).unwrap_or_else(|e| panic!("torn checkpoint {what}: {e}"));
    Some(c.state.iteration)
}

#[test]
fn a_killed_writer_leaves_the_old_or_the_new_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let path = out.join("checkpoint.json");
    let mut last_iteration = 0;
    for round in 0..12u64 {
        let mut args = vec!["train", "--steps", "100000000"];
        args.extend(["--checkpoint-every", "1", "--quiet"]);
        if round == 0 {
            args.extend(["--task", "tigerdoor", "--algo", "gpo-clip", "--out"]);
        } else {
            args.push("--resume");
        }
        args.push(out.to_str().unwrap());
        let mut child = Command::new(env!("CARGO_BIN_EXE_gpo"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Wait for this process's first checkpoint, however loaded the machine is, so
        // every round resumes from a real one; then kill at a varying point among the
        // writes that follow (one every iteration, a few ms each).
        let started = Instant::now();
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                panic!("round {round}: gpo train exited early with {status}");
            }
            let seen = checkpoint_iteration(&path, &format!("while round {round} runs"));
            if seen.is_some_and(|i| i > last_iteration) {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(300),
                "round {round}: no new checkpoint within 300 s"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(13 * round));
        child.kill().unwrap();
        child.wait().unwrap();
        let iteration = checkpoint_iteration(&path, &format!("after kill {}", round + 1))
            .expect("the checkpoint seen before the kill is still there");
        assert!(
            iteration > last_iteration,
            "round {round}: each resumed run moves the checkpoint forward ({last_iteration} -> {iteration})"
        );
        last_iteration = iteration;
    }
}

#[test]
fn a_checkpoint_whose_state_does_not_fit_its_config_is_refused() {
    let mut c = run(config(Algo::GpoClip, 1, 1), 1).checkpoint();
    c.config.num_envs += 1;
    let e = Trainer::resume(c, "edited.json").unwrap_err().to_string();
    assert!(e.contains("edited.json") && e.contains("num_envs"), "{e}");
}
