"""One viser server on a free port for the viz tests; each test gets a clean scene."""

from __future__ import annotations

import contextlib
import io

import pytest
import viser


@pytest.fixture(scope="module")
def server():
    # viser prints its address box on start; keep the test output clean.
    with contextlib.redirect_stdout(io.StringIO()):
        srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def scene(server):
    yield server.scene
    server.scene.remove_by_name("/modules")
