"""The wizard of a module whose technicians use a ChArUco board, in headless Chromium: the
instructions name the board, the live view detects it, the automatic sequence's partial views
count, and the coverage map counts the corners reached near the image's edges."""

from __future__ import annotations

import re

import pytest
from tests.frontend.test_pages_browser import JOB_TIMEOUT_MS, _click_and_wait_job, _open_step

pytestmark = pytest.mark.slow

CHARUCO = {"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07, "marker": 0.052,
           "dictionary": "DICT_4X4_50"}


@pytest.mark.timeout(900)
def test_the_wizard_guides_a_charuco_module_through_its_intrinsics(
    context, server, login, shoot
) -> None:
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    login(page, server, "tech")
    put = page.request.put(f"{server.url}/api/v1/modules/m4/board", data=CHARUCO)
    assert put.status == 200, put.text()
    page.reload()
    page.wait_for_selector("body[data-loaded='1']")
    card = page.locator(".module-card[data-module-id='m4']")
    assert card.locator("[data-field=board]").inner_text().startswith("ChArUco board (8x6")
    shoot(page, "overview-board-card", element=card)
    card.locator("button.start-full").click()
    page.wait_for_url(re.compile(r".*/sessions/\d+$"))
    page.wait_for_selector("body[data-loaded='1']")
    _open_step(page, "intrinsics")
    assert page.inner_text("#step-instructions").startswith(
        "Install the ChArUco board (8x6 squares of 70 mm, 52 mm markers of DICT_4X4_50)")
    assert "ChArUco board" in page.inner_text("#live-target")

    _click_and_wait_job(page, page.locator("#btn-run:not(.hidden)"))
    page.wait_for_selector("#coverage-plot .main-svg", timeout=JOB_TIMEOUT_MS)
    # the sequence ends on a partial view; the live view still detects what it sees
    page.wait_for_function("() => document.getElementById('live-badge').textContent"
                           ".includes('board found')", timeout=60_000)
    # the figures drawn from every view of the sequence (not from a refresh in its middle)
    page.wait_for_function("() => document.querySelectorAll('#tilt-plot .scatterlayer .point')"
                           ".length >= 20", timeout=60_000)
    # the simulated board holds still between frames: auto-capture would take it
    page.wait_for_function("() => document.getElementById('live-badge').textContent"
                           ".includes('still')", timeout=60_000)
    hint = page.inner_text("#coverage-hint")
    assert "Corners within 10% of the edges" in hint, hint
    assert page.inner_text("#coverage-plot").strip() != ""
    page.evaluate("window.scrollTo(0, 0)")
    page.set_viewport_size({"width": 1280, "height": 1700})
    page.wait_for_timeout(800)
    shoot(page, "wizard-charuco", readme=True, full_page=False)
    assert not errors, errors
