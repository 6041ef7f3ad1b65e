"""`calbench calibrate kinematic` and `calbench evaluate kinematic` (FORMATS.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from calbench.cli import calibrate_app, evaluate_app
from calbench.errors import InvalidInputError


@calibrate_app.command("kinematic")
def calibrate_kinematic(
    dataset: Annotated[Path, typer.Argument(help="calbench/kinematic-dataset@1 JSON file")],
    out: Annotated[Path, typer.Option("--out", help="where to write the result JSON")],
    variant: Annotated[str, typer.Option(help="full | offsets")] = "full",
    export: Annotated[str | None, typer.Option(
        "--export", help="urdf: also write the calibrated arm as URDF, --out with .urdf")] = None,
) -> None:
    """Calibrate an arm from joint readings and measured tool points."""
    # here, not at the top: `calbench --help` must not load the numerical libraries
    from calbench.io._document import check_output_path
    from calbench.io.kinematic_format import (
        VARIANTS,
        read_kinematic_dataset,
        result_to_dict,
        write_json,
    )
    from calbench.io.urdf import write_urdf
    from calbench.solve.kinematic import calibrate, evaluate

    if variant not in VARIANTS:
        raise InvalidInputError(f"--variant must be 'full' or 'offsets', got {variant!r}")
    if export not in (None, "urdf"):
        raise InvalidInputError(f"--export must be 'urdf', got {export!r}")
    check_output_path(out, out.with_suffix(".urdf") if export else None)
    data = read_kinematic_dataset(dataset)
    before = evaluate(data.robot, data)
    result = calibrate(data, variant)
    if export == "urdf":  # first: an arm URDF cannot express leaves no result either
        closed = result.camera_chain is not None
        write_urdf(out.with_suffix(".urdf"), result.robot,
                   root=None if closed else data.measurement_frame,
                   T_root_base=None if closed else result.T_m_b)
    write_json(out, result_to_dict(result))
    fit = result.fit
    typer.echo(f"kinematic calibration ({result.variant}) of {data.robot.name}: "
               f"{fit.n} samples, {len(result.parameters)} parameters estimated")
    typer.echo(f"  before: mean {before.fit.mean * 1e3:.3f} mm, max {before.fit.max * 1e3:.3f} mm")
    typer.echo(f"  after:  mean {fit.mean * 1e3:.3f} mm, max {fit.max * 1e3:.3f} mm, "
               f"rms {fit.rms * 1e3:.3f} mm")
    if result.unidentifiable:
        typer.echo(f"  held at nominal (unidentifiable): {', '.join(result.unidentifiable)}")
    typer.echo(f"  solve {result.solve_seconds * 1e3:.1f} ms; result written to {out}")
    if export == "urdf":
        typer.echo(f"  URDF written to {out.with_suffix('.urdf')}")


@evaluate_app.command("kinematic")
def evaluate_kinematic(
    result: Annotated[Path, typer.Argument(help="calbench/kinematic-result@1 JSON file")],
    dataset: Annotated[Path, typer.Argument(help="calbench/kinematic-dataset@1 JSON file")],
    verbose: Annotated[bool, typer.Option("--verbose", help="print every sample")] = False,
) -> None:
    """Errors of a calibrated arm on a data set (distances in mm)."""
    from calbench.io.kinematic_format import read_kinematic_dataset, read_kinematic_result
    from calbench.solve.kinematic import evaluate

    res = read_kinematic_result(result)
    data = read_kinematic_dataset(dataset)
    ev = evaluate(res, data)
    if verbose:
        for sid, err, r in zip(ev.ids, ev.errors, ev.residuals, strict=True):
            typer.echo(f"{sid}\t{err * 1e3:.3f} mm\t"
                       f"({r[0] * 1e3:+.3f}, {r[1] * 1e3:+.3f}, {r[2] * 1e3:+.3f})")
    typer.echo(f"mean {ev.fit.mean * 1e3:.3f} mm, max {ev.fit.max * 1e3:.3f} mm, "
               f"rms {ev.fit.rms * 1e3:.3f} mm, n {ev.fit.n}")
