"""The offline demo behind `make demo`: simulate a module, calibrate its cameras, compare.

It writes a synthetic data set with the simulator (`calbench sim dataset`, rendered by the
project's own ray-casting renderer), runs `calbench calibrate intrinsics` on each camera and
`calbench calibrate stereo` on the pairs, then prints every recovered parameter next to the
simulator's ground truth. The browser workbench replaces this once the server exists.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from calbench.cli import main as calbench_main
from calbench.geometry.se3 import rotation_angle

BOARD = ["--board", "chessboard", "--cols", "9", "--rows", "6", "--square", "0.08"]


def _run(argv: list[str]) -> None:
    print("$ calbench " + " ".join(argv[:8]) + (" ..." if len(argv) > 8 else ""), flush=True)
    try:
        calbench_main(argv)
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise SystemExit(f"demo: `calbench {argv[0]} {argv[1]}` failed") from exc


def _camera_rows(label: str, est: dict, true: dict) -> list[tuple[str, float, float]]:
    K_e, K_t = np.asarray(est["K"]), np.asarray(true["K"])
    rows = [
        (f"{label} fx [px]", K_e[0, 0], K_t[0, 0]),
        (f"{label} fy [px]", K_e[1, 1], K_t[1, 1]),
        (f"{label} cx [px]", K_e[0, 2], K_t[0, 2]),
        (f"{label} cy [px]", K_e[1, 2], K_t[1, 2]),
    ]
    names = ("k1", "k2", "p1", "p2", "k3")
    for name, e, t in zip(names, est["dist"], true["dist"], strict=False):
        rows.append((f"{label} {name}", e, t))
    return rows


def _report(out: Path) -> None:
    truth = json.loads((out / "truth.json").read_text())["stereo"]
    left = json.loads((out / "left.json").read_text())
    right = json.loads((out / "right.json").read_text())
    stereo = json.loads((out / "stereo.json").read_text())
    rows = _camera_rows("left ", left, truth["left"]) + _camera_rows("right", right, truth["right"])
    T_e, T_t = np.asarray(stereo["T_r_l"]), np.asarray(truth["T_r_l"])
    rows.append(
        ("baseline [mm]", 1e3 * np.linalg.norm(T_e[:3, 3]), 1e3 * np.linalg.norm(T_t[:3, 3]))
    )
    rot_err = np.degrees(rotation_angle(T_e[:3, :3] @ T_t[:3, :3].T))
    print(f"\n{'parameter':<18}{'recovered':>14}{'true':>14}{'error':>12}")
    for name, e, t in rows:
        print(f"{name:<18}{e:>14.5f}{t:>14.5f}{e - t:>12.5f}")
    print(f"{'T_r_l rotation error [deg]':<32}{float(rot_err):>12.4f}")
    print(f"stereo RMS {stereo['rms_px']:.3f} px, epipolar RMS {stereo['epipolar_rms_px']:.3f} px")


def run(out: Path) -> None:
    """Simulate the kiwifruit module into `out`, calibrate it and print recovered vs true."""
    _run(["sim", "dataset", "--preset", "kiwifruit", "--seed", "0", "--out", str(out)])
    for side in ("left", "right"):
        images = sorted(str(p) for p in (out / "intrinsics" / side).glob("*.png"))
        _run(["calibrate", "intrinsics", *BOARD, "--out", str(out / f"{side}.json"), *images])
    lefts = sorted(str(p) for p in (out / "stereo" / "left").glob("*.png"))
    rights = sorted(str(p) for p in (out / "stereo" / "right").glob("*.png"))
    _run(
        [
            "calibrate",
            "stereo",
            *BOARD,
            "--left",
            *lefts,
            "--right",
            *rights,
            "--out",
            str(out / "stereo.json"),
        ]
    )
    _report(out)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        run(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory(prefix="calbench-demo-") as tmp:
            run(Path(tmp))
