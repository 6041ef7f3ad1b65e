"""`calbench demo --auto-calibrate`: the time until all four simulated modules are published
(target <= 60 s here), with the time of each step, from the demo's own report. The baseline
named beside it: the same four calibrations one module at a time would take the sum of the
per-module times."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import time


def main() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "CALBENCH_VISER_PORT": "-1", "OPENBLAS_NUM_THREADS": "1"}
    data = tempfile.mkdtemp(prefix="calbench-bench-demo-")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "calbench.cli", "demo", "--auto-calibrate",
                             "--port", str(port), "--data-dir", data], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines, per_module = [], []
    assert proc.stdout is not None
    try:
        for line in proc.stdout:
            lines.append(line.rstrip())
            got = re.match(r"(m\d) published after ([\d.]+) s \((.*)\)", line)
            if got:
                steps = dict(re.findall(r"([\w-]+) ([\d.]+) s", got.group(3)))
                per_module.append((got.group(1), float(got.group(2)),
                                   {k: float(v) for k, v in steps.items()}))
            if line.startswith("all 4 modules published"):
                break
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    wall = time.monotonic() - t0
    if len(per_module) != 4:
        raise SystemExit("demo did not publish four modules:\n" + "\n".join(lines[-20:]))
    print("== calbench demo --auto-calibrate (four simulated kiwifruit modules, two at a time)")
    for module, at, steps in per_module:
        print(f"{module} published at {at:5.1f} s: " +
              ", ".join(f"{k} {v:.1f} s" for k, v in steps.items()))
    serial = sum(sum(steps.values()) for _, _, steps in per_module)
    last = max(at for _, at, _ in per_module)
    print(f"all published {last:.1f} s after the server started ({wall:.1f} s with start-up); "
          f"target <= 60 s")
    print(f"one module at a time would take {serial:.1f} s: two at a time is "
          f"{serial / last:.2f}x faster on 2 cores")


if __name__ == "__main__":
    main()
