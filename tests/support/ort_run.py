"""Runs an ONNX model with onnxruntime over a sequence of observations (the cross-check in tests/integration/onnx_interop.rs).

    python3 tests/support/ort_run.py MODEL.onnx OUTPUT_NAME steps.json > outputs.json

steps.json is [{"reset": bool, "obs": [f32, ...]}, ...]. Recurrent state
inputs (a float input other than the first, shaped [1, 1, H]) start at zero,
are reset where asked, and are fed the state output of the same position
among the outputs that have the input's shape. Prints [[f32, ...], ...],
the named output per step, each value printed exactly.
"""
import json
import sys

import numpy as np
import onnxruntime as ort


def main():
    model, output = sys.argv[1], sys.argv[2]
    with open(sys.argv[3]) as f:
        steps = json.load(f)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    s = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    inputs = s.get_inputs()
    obs_name = inputs[0].name
    states = [i for i in inputs[1:]]
    outs = [o.name for o in s.get_outputs()]
    # State outputs: the outputs after the first two whose shape is [1, 1, H], in order.
    state_outs = [o.name for o in s.get_outputs() if len(o.shape) == 3][: len(states)]
    h = {}
    result = []
    for st in steps:
        if st.get("reset", False) or not h:
            h = {i.name: np.zeros([d if isinstance(d, int) else 1 for d in i.shape], np.float32) for i in states}
        feed = {obs_name: np.asarray(st["obs"], np.float32).reshape(1, -1)}
        feed.update(h)
        got = dict(zip(outs, s.run(outs, feed)))
        for i, o in zip(states, state_outs):
            h[i.name] = got[o]
        result.append([float(v) for v in np.asarray(got[output], np.float32).reshape(-1)])
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
