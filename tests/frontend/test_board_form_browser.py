"""The board card of a module's history page in headless Chromium: a technician sets m1's board
to a ChArUco board through the form (millimetres in the form, metres in the API), a board the
server refuses shows the server's own message and changes nothing, a module with a moving head
has no board and no form, and a viewer reads the board without a form. Screenshot
docs/images/module-board.png."""

from __future__ import annotations

import json

import pytest
from tests.frontend.test_pages_browser import _watch_errors

pytestmark = pytest.mark.slow

CHARUCO = {"kind": "charuco", "cols": 8, "rows": 6, "square": 0.07, "marker": 0.052,
           "dictionary": "DICT_4X4_50"}
CHARUCO_WORDS = "ChArUco board (8x6 squares of 70 mm, 52 mm markers of DICT_4X4_50)"


def _open_history(page, server, module_id: str) -> None:
    page.goto(f"{server.url}/modules/{module_id}/history")
    page.wait_for_selector("body[data-loaded='1']")


def _save(page, fields: dict[str, str]) -> None:
    for name, value in fields.items():
        page.fill(f"#board-form input[name={name}]", value)
    page.click("#board-save")


def test_a_technician_sets_the_board_through_the_form_and_a_refused_one_changes_nothing(
    context, server, login, shoot
) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "tech")
    board_api = f"{server.url}/api/v1/modules/m1/board"
    before = page.request.get(board_api).json()
    try:
        _open_history(page, server, "m1")
        card = page.locator("#board-card")
        assert card.locator("#board-words").inner_text() == before["words"].removeprefix("the ")
        assert card.locator("#board-fields dd[data-field=square]").inner_text() == (
            f"{before['board']['square'] * 1e3:g} mm")

        page.select_option("#board-kind", "charuco")
        assert page.is_visible("#board-form [data-field=marker]")
        assert page.is_hidden("#board-form [data-field=dot_radius]")
        page.select_option("#board-form select[name=dictionary]", "DICT_4X4_50")
        _save(page, {"cols": "8", "rows": "6", "square": "70", "marker": "52"})
        page.wait_for_selector("#board-saved")
        assert card.locator("#board-words").inner_text() == CHARUCO_WORDS
        assert card.locator("#board-fields dd[data-field=marker]").inner_text() == "52 mm"
        assert "Sessions started before keep the board they started with" in page.inner_text(
            "#board-saved")
        assert page.request.get(board_api).json()["board"] == CHARUCO
        page.evaluate("window.scrollTo(0, 0)")
        shoot(page, "module-board", readme=True, element=card)

        # A marker as large as its square: the server's message beside the form, nothing stored
        _save(page, {"marker": "70"})
        page.wait_for_selector("#board-error:not(.hidden)")
        refused = page.request.put(board_api, data={**CHARUCO, "marker": 0.07})
        assert refused.status == 422
        assert page.inner_text("#board-error") == refused.json()["detail"]
        assert "smaller than the square" in refused.json()["detail"]
        shoot(page, "module-board-refused", element=card)
        assert page.request.get(board_api).json()["board"] == CHARUCO
        assert card.locator("#board-words").inner_text() == CHARUCO_WORDS
        assert page.locator("#board-saved").count() == 0  # the former save's notice is gone
    finally:
        page.request.put(board_api, data=before["board"])  # the session's other tests use m1
    assert not errors, errors


def test_a_module_with_a_moving_head_shows_the_sphere_and_no_form(
    context, server, login
) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "tech")
    status_url = f"{server.url}/api/v1/modules/m2/status"
    # the simulated harvester has no moving head: m2's status as a Robonaut module's says it
    status = {**page.request.get(status_url).json(), "board": "the sphere in the hand (60 mm)",
              "uses_board": False}
    page.route(status_url, lambda route: route.fulfill(
        status=200, content_type="application/json", body=json.dumps(status)))
    _open_history(page, server, "m2")
    assert page.inner_text("#board-words") == "sphere in the hand (60 mm)"
    assert "uses no board" in page.inner_text("#board-in-view")
    assert page.locator("#board-form, #board-fields").count() == 0
    assert not errors, errors


def test_a_viewer_reads_the_board_without_a_form(context, server, login) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "viewer")
    board = page.request.get(f"{server.url}/api/v1/modules/m1/board").json()
    _open_history(page, server, "m1")
    assert page.inner_text("#board-words") == board["words"].removeprefix("the ")
    assert page.locator("#board-fields dd[data-field=kind]").count() == 1
    assert page.locator("#board-form, #board-kind, #board-save").count() == 0
    assert not errors, errors
