"""Writes the fuzz targets' seed corpora into fuzz/seeds/<target>/: the
project's fixtures and the inputs of the hostile-input campaign (issue 25)
that once crashed, aborted or hung a reader.

Usage (from the repository root, needs `pip install mcap`):
    python3 fuzz/make_seeds.py
"""

import json
import os
import shutil
import struct

import mcap.writer
from mcap.reader import make_reader

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEEDS = os.path.join(ROOT, "fuzz", "seeds")


def out(target, name, data):
    d = os.path.join(SEEDS, target)
    os.makedirs(d, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(d, name), mode) as f:
        f.write(data)


def copy(target, rel):
    out(target, os.path.basename(rel), open(os.path.join(ROOT, rel), "rb").read())


def gpo_log(messages, chunked=True, channel_before=True, statistics=True):
    """A gpo log written by mcap's Python writer: `messages` is a list of
    (channel id, step dict); channel 1 is /gpo/step."""
    import io

    buf = io.BytesIO()
    w = mcap.writer.Writer(buf, use_chunking=chunked, use_statistics=statistics)
    w.start()
    schema = w.register_schema("gpo.Step", "jsonschema", b"{}")
    meta = {
        "format": "gpo-log", "version": "1", "model_sha256": "0" * 64, "task": "cartpole-stateless",
        "seed": "1", "obs_dim": "2", "action_dim": "1", "action": "continuous",
        "reference": "bit-exact", "actions": "deterministic", "dt": "0.02",
        "writer": "fuzz/make_seeds.py", "source": "synthetic",
    }
    if channel_before:
        w.register_channel("/gpo/step", "json", schema)
    w.add_metadata("gpo", meta)
    for i, (ch, step) in enumerate(messages):
        t = i * 20_000_000
        w.add_message(ch, t, json.dumps(step).encode(), t, sequence=i)
    if not channel_before:
        w.register_channel("/gpo/step", "json", schema)
    w.finish()
    return buf.getvalue()


def step(e, t):
    return {"episode": e, "step": t, "obs": [0.5, -0.25], "action": [0.125]}


def main():
    shutil.rmtree(SEEDS, ignore_errors=True)
    # MCAP: the fixtures, then the campaign's regressions.
    copy("mcap_log", "fixtures/logs/cartpole-hard/run.mcap")
    good = [(1, step(0, t)) for t in range(4)]
    out("mcap_log", "good-unchunked.mcap", gpo_log(good, chunked=False))
    out("mcap_log", "undefined-channel.mcap", gpo_log(good[:2] + [(7, step(0, 2))] + good[3:]))
    out("mcap_log", "channel-after-messages.mcap", gpo_log(good, channel_before=False))
    out("mcap_log", "lost-step.mcap", gpo_log(good[:2] + good[3:]))
    out("mcap_log", "duplicate-step.mcap", gpo_log(good + good[3:]))
    # A string length flipped to ~4 GiB (the channel's topic, unchunked).
    raw = bytearray(gpo_log(good, chunked=False, statistics=False))
    at = raw.find(b"/gpo/step") - 4
    raw[at + 3] = 0xF0
    out("mcap_log", "huge-string-length.mcap", bytes(raw))
    copy("mcap_ros2", "fixtures/logs/ros2/policy.mcap")
    # Step bodies: JSON and binary.
    out("step_message", "step.json", json.dumps(step(3, 7)))
    body = struct.pack("<QQBHH", 3, 7, 2 | 4, 2, 1) + struct.pack("<fff", 0.5, -0.25, 0.125) + struct.pack("<d", 1.0)
    out("step_message", "step.bin", body)
    for name in ["mlp", "gru", "history", "onnx-mlp", "onnx-gru"]:
        out("model_json", name + ".json", open(os.path.join(ROOT, "fixtures/golden", name, "model.json"), "rb").read())
    for name in ["history.json"]:
        copy("checkpoint", "fixtures/checkpoints/" + name)
    # A whole training checkpoint (config and resume state beside the policy).
    import subprocess
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        # Tiny networks keep the seed small (a few KB) for the mutator.
        cfg = os.path.join(d, "tiny.toml")
        with open(cfg, "w") as f:
            f.write("hidden = [4]\nnum_envs = 2\nunroll = 8\nminibatches = 1\neval_episodes = 4\n")
        subprocess.run(["cargo", "run", "--release", "--quiet", "--", "train", "--task", "tigerdoor",
                        "--algo", "gpo-clip", "--steps", "32", "--seed", "1", "--config", cfg,
                        "--out", os.path.join(d, "run"), "--quiet"],
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        out("checkpoint", "tigerdoor-train.json", open(os.path.join(d, "run", "checkpoint.json"), "rb").read())
    for name in sorted(os.listdir(os.path.join(ROOT, "docs/configs"))):
        if name.endswith(".toml"):
            copy("config_toml", "docs/configs/" + name)
    for key, value in [("unroll", "0"), ("clip_eps", "-1.0"), ("hidden", "[1000000000000]"),
                       ("num_envs", "9223372036854775807"), ("epochs", "1000000000")]:
        out("config_toml", f"regress-{key}.toml", f'task = "cartpole-hard"\n{key} = {value}\n')
    spec = ('[options]\nmethods = ["ibp", "crown"]\n[[property]]\naction = 0\nlimits = [-1.0, 1.0]\n'
            'obs_low = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\nobs_high = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\n')
    out("spec_toml", "property.toml", spec)
    out("spec_toml", "empty-methods.toml", spec.replace('["ibp", "crown"]', "[]"))
    out("spec_toml", "empty-case.toml", '[[query]]\nname = "q"\ncase = []\n')
    decl = "".join(f"(declare-const X_{i} Real)\n" for i in range(8)) + "(declare-const Y_0 Real)\n"
    box = "".join(f"(assert (>= X_{i} 0))\n(assert (<= X_{i} 0.1))\n" for i in range(8))
    out("vnnlib", "box.vnnlib", decl + box + "(assert (or (>= Y_0 2) (<= Y_0 -2)))\n")
    out("vnnlib", "deep-nesting.vnnlib", decl + "(assert " + "(and " * 300 + "(<= Y_0 1)" + ")" * 301 + "\n")
    for name in ["small_sat.vnnlib", "small_unsat.vnnlib"]:
        copy("vnnlib", "fixtures/vnnlib/" + name)
    for name in ["mlp_actor.onnx", "gru_actor.onnx"]:
        copy("onnx", "fixtures/onnx/" + name)
    copy("nnet", "fixtures/onnx/small.nnet")


if __name__ == "__main__":
    main()
