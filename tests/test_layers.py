"""The import-linter contracts of pyproject.toml hold (the layers of DESIGN.md)."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_layers_hold() -> None:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    assert exe is not None, "import-linter is not installed in this environment"
    result = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_workflow_contract_names_every_hardware_module_but_the_protocols() -> None:
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    contract = next(
        c
        for c in config["tool"]["importlinter"]["contracts"]
        if c["name"].startswith("The workflow reaches hardware only")
    )
    hardware = ROOT / "backend" / "calbench" / "hardware"
    modules = {
        f"calbench.hardware.{p.stem if p.is_file() else p.name}"
        for p in hardware.iterdir()
        if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()
    }
    assert set(contract["forbidden_modules"]) == modules - {"calbench.hardware.protocols"}
