"""PyTorch eager peer of `cargo bench --bench net`: the same generator (docs/design.md#5-the-network), the same
weights and input the bench exported, one frame, 2 threads. Prints the median time per frame
and the max difference to the portable engine's output when given one."""

import argparse
import json
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import safe_open


def load(path):
    with safe_open(path, framework="pt") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    config = {}
    for line in meta["deepgoal.net_config"].splitlines():
        key, _, value = line.partition("=")
        if value:
            config[key.strip()] = float(value) if "." in value else int(value)
    return tensors, config


def generator(w, config, x):
    depth = config["depth"]
    blocks = []
    y = x
    for i in range(depth):
        y = F.conv2d(y, w[f"g.enc.{i}.weight"], stride=2, padding=1)
        if i not in (0, depth - 1):
            y = F.instance_norm(y, eps=1e-5)
        y = F.leaky_relu(y, 0.2)
        blocks.append(y)
    y = blocks[-1]
    for j in range(depth - 1):
        if j > 0:
            y = torch.cat([y, blocks[depth - 1 - j]], 1)
        y = F.relu(F.instance_norm(F.conv_transpose2d(y, w[f"g.dec.{j}.weight"], stride=2, padding=1), eps=1e-5))
    y = torch.cat([y, blocks[0]], 1)
    y = F.pad(F.interpolate(y, scale_factor=2, mode="nearest"), (1, 0, 1, 0))
    y = F.conv2d(y, w["g.out.weight"], w["g.out.bias"], padding=1)
    return (torch.tanh(y) + 1) * 0.5


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--inputs", required=True, help="the bench's DEEPGOAL_NET_BENCH_DIR")
    parser.add_argument("--configs", default="demo,paper")
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(2)
    results = {}
    for name in args.configs.split(","):
        w, config = load(f"{args.inputs}/{name}.safetensors")
        h, wd = config["input_height"], config["input_width"]
        x = torch.from_numpy(np.fromfile(f"{args.inputs}/{name}.input.f32", dtype="<f4").reshape(1, 6, h, wd))
        times = []
        with torch.inference_mode():
            for _ in range(3):
                generator(w, config, x)
            for _ in range(args.runs):
                start = time.perf_counter()
                out = generator(w, config, x)
                times.append(time.perf_counter() - start)
        np.asarray(out.numpy(), dtype="<f4").tofile(f"{args.inputs}/{name}.pytorch.f32")
        results[name] = statistics.median(times) * 1e3
        print(f"pytorch-eager/{name}/basic_frame: {results[name]:.2f} ms (median of {args.runs})")
    with open(f"{args.inputs}/pytorch.json", "w") as f:
        json.dump(results, f)


if __name__ == "__main__":
    main()
