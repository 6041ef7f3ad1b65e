"""`calbench calibrate hand-eye`: hand-eye calibration from pose streams on file.

Robot poses and camera-to-target poses either as two timestamped CSV streams (--robot,
--camera; the ETH layout) or as one file of transform pairs (--pairs; the CamOdoCal layout),
read by io/pose_streams_format.py and documented in docs/hand-eye.md; eye-in-hand AX = XB or
eye-to-hand AX = ZB (solve/handeye_run.py). Writes calbench/hand-eye@1 to --out and prints the
solution, the outliers with their reasons and the floor ratio the solver predicts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from calbench.cli import calibrate_app
from calbench.errors import InvalidInputError

SETUPS = {"eye-in-hand": "eye_in_hand", "eye-to-hand": "eye_to_hand"}
ROBOT_POSES = ("hand-in-base", "base-in-hand")
CAMERA_POSES = ("target-in-camera", "camera-in-target")


def _choice(value: str, allowed, option: str) -> None:
    if value not in allowed:
        raise InvalidInputError(f"{option} must be one of {', '.join(allowed)}, got {value!r}")


@calibrate_app.command("hand-eye")
def calibrate_hand_eye_command(
    out: Annotated[Path, typer.Option("--out", help="where to write the result JSON")],
    setup: Annotated[str, typer.Option(help="eye-in-hand (AX = XB) | eye-to-hand (AX = ZB)")
                     ] = "eye-in-hand",
    robot: Annotated[Path | None, typer.Option(help="robot poses, CSV t,x,y,z,qx,qy,qz,qw")
                     ] = None,
    camera: Annotated[Path | None, typer.Option(help="camera poses, CSV t,x,y,z,qx,qy,qz,qw")
                      ] = None,
    pairs: Annotated[Path | None, typer.Option(help="OpenCV YAML of paired T1_i, T2_i")] = None,
    robot_poses: Annotated[str, typer.Option(help="hand-in-base | base-in-hand")
                           ] = "hand-in-base",
    camera_poses: Annotated[str, typer.Option(help="target-in-camera | camera-in-target")
                            ] = "target-in-camera",
    time_offset: Annotated[float | None, typer.Option(
        help="s added to camera times to get robot times (default: estimated)")] = None,
    spacing: Annotated[float, typer.Option(help="least time between camera poses used, s")
                       ] = 0.5,
    method: Annotated[str | None, typer.Option(
        help="closed form: PARK_NUMPY, TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS, SHAH, LI "
             "(default PARK_NUMPY eye-in-hand, SHAH eye-to-hand)")] = None,
    robust: Annotated[bool, typer.Option(help="drop outlier pairs, with the reason")] = True,
) -> None:
    """Hand-eye calibration from recorded robot and camera poses."""
    # here, not at the top: `calbench --help` must not load the numerical libraries
    import numpy as np

    from calbench.geometry.se3 import invert, to_quat_t
    from calbench.io._document import check_output_path, write_document
    from calbench.io.handeye_run_format import hand_eye_run_to_dict
    from calbench.io.pose_streams_format import read_pose_csv, read_transform_pairs
    from calbench.solve.handeye_run import pair_streams, run_hand_eye

    _choice(setup, SETUPS, "--setup")
    _choice(robot_poses, ROBOT_POSES, "--robot-poses")
    _choice(camera_poses, CAMERA_POSES, "--camera-poses")
    if (pairs is None) == (robot is None or camera is None) or (pairs and (robot or camera)):
        raise InvalidInputError("give either --robot and --camera (two pose streams) or "
                                "--pairs (one file of transform pairs)")
    check_output_path(out)
    if pairs is not None:
        r, c = read_transform_pairs(pairs)
    else:
        assert robot is not None and camera is not None
        r, c = read_pose_csv(robot), read_pose_csv(camera)
    T_b_t = r.poses if robot_poses == "hand-in-base" else invert(r.poses)
    T_c_g = c.poses if camera_poses == "target-in-camera" else invert(c.poses)
    kind = SETUPS[setup]
    paired = pair_streams(r.times, T_b_t, c.times, T_c_g, setup=kind, spacing=spacing,
                          time_offset=time_offset)
    run = run_hand_eye(paired, setup=kind, method=method, robust=robust)
    write_document(out, hand_eye_run_to_dict(run))
    res = run.result
    offset = "" if paired.time_offset is None else (
        f", time offset {paired.time_offset * 1e3:+.1f} ms "
        f"({'estimated' if paired.offset_estimated else 'given'})")
    typer.echo(f"hand-eye calibration ({kind}, {res.method}"
               f"{' + refinement' if res.refined else ''}): {len(paired.T_b_t)} pairs from "
               f"{len(c)} camera poses{offset}")
    for name, T in zip(res.frames, (res.X, res.Z), strict=True):
        q, t = to_quat_t(T)
        typer.echo(f"  {name}: t ({', '.join(f'{v * 1e3:.1f}' for v in t)}) mm, "
                   f"q xyzw ({', '.join(f'{v:.4f}' for v in q)})")
    typer.echo(f"  residual RMS {np.sqrt(np.mean(res.residual_trans ** 2)) * 1e3:.2f} mm, "
               f"{np.degrees(np.sqrt(np.mean(res.residual_rot ** 2))):.3f} deg")
    typer.echo(f"  floor (Cramer-Rao for these pairs and the estimated noise): "
               f"{np.degrees(run.floor[0]):.3f} deg, {run.floor[1] * 1e3:.2f} mm; the solver "
               f"predicts {run.floor_ratio[0]:.2f}x / {run.floor_ratio[1]:.2f}x the floor "
               f"(rotation / translation); the closed form lies {run.closed_form_distance[0]:.1f}"
               f" / {run.closed_form_distance[1]:.1f} floor units from it")
    typer.echo(f"  outliers: {len(res.outliers) or 'none'}")
    for reason in run.outlier_reasons:
        typer.echo(f"    {reason}")
    typer.echo(f"  result written to {out}")
