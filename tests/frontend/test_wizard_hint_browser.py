"""The next-view hint in the wizard, in real headless Chromium (issue 10 point 4): before three
views the card says what to capture; after the automatic sequence it says where to put the
board in the technician's words and draws the hinted board's outline over the last capture
and over the live view, for the camera chosen. The screenshot docs/images/wizard-hint.png
shows the card."""

from __future__ import annotations

import re

import pytest

pytestmark = pytest.mark.slow

JOB_TIMEOUT_MS = 240_000


def test_the_wizard_shows_and_draws_the_next_view_hint(context, server, login, shoot) -> None:
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    login(page, server, "tech")
    page.locator(".module-card[data-module-id='m3'] button.start-full").click()
    page.wait_for_url(re.compile(r".*/sessions/\d+$"))
    page.wait_for_selector("#wizard-root[data-step='intrinsics']")
    page.wait_for_selector("#hint-card[data-hint='needed']")
    assert "at least 3 views" in page.inner_text("#hint-text")
    assert page.locator("#hint-view.hidden").count() == 1

    page.click("#btn-run")
    page.wait_for_selector("#hint-card[data-hint='shown']", timeout=JOB_TIMEOUT_MS)
    page.wait_for_function("() => document.getElementById('progress').dataset.state === 'done'",
                           timeout=JOB_TIMEOUT_MS)  # fmt: skip
    page.wait_for_function("() => Number(document.getElementById('hint-card').dataset.views)"
                           " >= 30", timeout=JOB_TIMEOUT_MS)  # fmt: skip
    text = page.inner_text("#hint-text")
    assert "of the left image" in text and "m from the camera" in text and " -> " in text
    box = page.locator("#hint-svg").get_attribute("viewBox").split()
    w, h = float(box[2]), float(box[3])
    points = [tuple(map(float, p.split(",")))
              for p in page.locator("#hint-svg polygon").get_attribute("points").split()]
    assert len(points) == 4 and all(0 < u < w and 0 < v < h for u, v in points)
    page.wait_for_function("() => document.getElementById('hint-img').naturalWidth > 0")
    page.evaluate("document.getElementById('toast')?.classList.add('hidden')")
    shoot(page, "wizard-hint", readme=True, element=page.locator("#hint-card"))

    # the same outline over the left half of the live view (left and right side by side)
    live = page.locator("#live-hint-svg polygon").get_attribute("points").split()
    assert [tuple(map(float, p.split(","))) for p in live] == points
    assert page.locator("#live-hint-svg").get_attribute("viewBox").split()[2:] == [
        str(int(2 * w)), str(int(h))]
    page.wait_for_function("() => Number(document.getElementById('live-img').dataset.frames"
                           " || 0) >= 1")  # fmt: skip
    shoot(page, "wizard-hint-live", element=page.locator("#live-card"))

    page.click("#hint-sides button[data-side='right']")
    page.wait_for_function("() => document.getElementById('hint-text').textContent"
                           ".includes('of the right image')")  # fmt: skip
    assert "right" in page.locator("#hint-img").get_attribute("src")
    right = [tuple(map(float, p.split(","))) for p in
             page.locator("#live-hint-svg polygon").get_attribute("points").split()]
    assert all(w < u < 2 * w for u, _ in right)
    assert not errors, errors
