#!/usr/bin/env python3
"""Whole-process `gearforge derive --format json` and its per-stage breakdown (`--timings`):
the median of each over repeated runs, for shipped models and generated chains.

    cargo build --release
    python3 benches/derive_stages.py [--runs N] [--binary PATH] MODEL.yaml|chainN ...

`chainN` is a chain of N bodies, meshes and shafts alternating, every stiffness unknown (the
chain of `core/benches/derive.rs`), written to a temporary file.
"""

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGES = [
    "load",
    "lagrangian",
    "elimination",
    "structure",
    "simplification",
    "intervals",
    "printing",
    "total",
]


def chain_yaml(n):
    s = f'name: chain{n}\ndescription: "chain"\nparameters:\n'
    for i in range(n):
        s += f"  J{i}: {{ value: {1.0 + 0.1 * i} }}\n  b{i}: {{ value: 0.0{i + 1} }}\n"
    for i in range(n - 1):
        s += f"  r{i}: {{ value: 0.{i + 2} }}\n  k{i}: {{ nominal: {10 + i}, range: [{5 + i}, {20 + i}] }}\n"
    s += "train:\n  bodies:\n"
    for i in range(n):
        s += f"    - {{ name: body{i}, inertia: J{i}, damping: b{i} }}\n"
    s += "  couplings:\n"
    for i in range(n - 1):
        if i % 2 == 0:
            s += f"    - {{ kind: mesh, from: body{i}, to: body{i + 1}, radii: [r{i}, r{i}], stiffness: k{i} }}\n"
        else:
            s += f"    - {{ kind: shaft, from: body{i}, to: body{i + 1}, stiffness: k{i} }}\n"
    poles = ", ".join(["-1"] * (2 * n - 1))
    s += (
        f"  input: body0\n  output: body{n - 1}\ndisturbance: {{ bound: 0.1 }}\n"
        f"controller:\n  surface: {{ poles: [{poles}] }}\n  switching: {{ gain: 1 }}\n"
        f"  adaptation: {{ gain: 1 }}\n  sample_time: 0.001\n"
    )
    return s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=11)
    ap.add_argument("--binary", default=str(ROOT / "target" / "release" / "gearforge"))
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print("model           process  " + " ".join(f"{s:>9}" for s in STAGES) + "   (ms, medians)")
    for m in args.models:
        if m.startswith("chain"):
            path = tmp / f"{m}.yaml"
            path.write_text(chain_yaml(int(m[5:])))
        else:
            path = Path(m)
        wall, stage = [], {s: [] for s in STAGES}
        for _ in range(args.runs):
            cmd = [args.binary, "derive", str(path), "--format", "json"]
            start = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            wall.append(time.perf_counter() - start)
            out = subprocess.run(
                cmd + ["--timings"], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
            )
            for line in out.stderr.decode().splitlines():
                f = line.split()
                if f and f[0] in stage:
                    stage[f[0]].append(float(f[1]))
        name = path.stem
        print(
            f"{name:<14} {statistics.median(wall) * 1e3:8.2f}  "
            + " ".join(f"{statistics.median(stage[s]):9.2f}" for s in STAGES)
        )


if __name__ == "__main__":
    main()
