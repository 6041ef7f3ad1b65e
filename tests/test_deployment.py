"""The deployment files: `docker compose config` accepts docker-compose.yml (with and without
the scale-out profile), and the Dockerfile copies only what the repository has."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _compose() -> list[str]:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"],
                                                 capture_output=True).returncode == 0:
        return ["docker", "compose"]
    pytest.skip("neither docker-compose nor docker compose is installed (Debian: docker-compose)")


@pytest.mark.parametrize(("profile", "services"), [
    (None, {"app"}),
    ("scale", {"app", "app-scaled", "worker", "postgres", "redis"}),
])
def test_compose_config_is_valid(profile: str | None, services: set[str]) -> None:
    cmd = _compose() + ["-f", str(ROOT / "docker-compose.yml")]
    if profile:
        cmd += ["--profile", profile]
    done = subprocess.run(cmd + ["config", "--services"], capture_output=True, text=True,
                          cwd=ROOT)
    assert done.returncode == 0, done.stderr
    # docker-compose 1.x lists every service whatever the profile; 2.x only the active ones
    assert services <= set(done.stdout.split())
    assert subprocess.run(cmd + ["config", "-q"], capture_output=True, cwd=ROOT).returncode == 0


def test_the_dockerfile_copies_what_exists() -> None:
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if line.startswith("COPY "):
            for source in line.split()[1:-1]:
                assert (ROOT / source).exists(), source


def test_the_server_binds_loopback_unless_told() -> None:
    from calbench.settings import Settings

    assert Settings().host == "127.0.0.1"
    compose = (ROOT / "docker-compose.yml").read_text()
    assert "127.0.0.1:8000:8000" in compose  # published on the host's loopback only
