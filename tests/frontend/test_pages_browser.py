"""The workbench's pages in real headless Chromium against the real app with simulated modules.

A technician logs in, sees the four modules, starts a full calibration of m1 and steps through
it in the wizard to publishing: capture from the live view, a reload in the middle of a step
comes back to it, the automatic sequence and the solvers report their progress over the
server-sent events, the results are drawn as plotly figures, the 3D view loads in its iframe.
A viewer sees the same pages without a single control, and the API refuses them anyway.
Screenshots go to tests/artifacts/ and the README's to docs/images/.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

JOB_TIMEOUT_MS = 240_000


def _watch_errors(page) -> list[str]:
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    return errors


def test_a_visitor_is_sent_to_the_log_in_page(context, server, login, shoot) -> None:
    page = context.new_page()
    page.goto(server.url + "/")
    page.wait_for_url(re.compile(r".*/login\?next=%2F$"))
    page.fill("#name", "tech")
    page.fill("#password", "not the password")
    page.click("#login-submit")
    page.wait_for_selector("#login-error:not(.hidden)")
    assert "Wrong name or password" in page.inner_text("#login-error")


def test_overview_shows_the_four_modules_with_their_state(context, server, login, shoot) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "tech")
    modules = page.request.get(server.url + "/api/v1/modules").json()
    cards = page.locator(".module-card")
    assert cards.count() == len(modules)
    ids = [cards.nth(i).get_attribute("data-module-id") for i in range(len(modules))]
    assert sorted(ids) == sorted(m["id"] for m in modules)
    harvester = page.locator(".harvester").first  # the kiwifruit harvester, its four modules
    assert harvester.locator(".module-card").count() == 4
    for i in range(len(modules)):
        card = cards.nth(i)
        assert card.locator("[data-field=version]").inner_text()
        assert card.locator("[data-field=due]").inner_text() in {"due", "not due"} or card.locator(
            "[data-field=due] .pill").count() == 1
        assert card.locator("button.start-full").count() == 1
        assert card.locator("button.start-daily").count() == 1
    assert page.inner_text("#user-role") == "technician"
    assert not errors, errors


def test_a_viewer_sees_everything_and_no_controls(context, server, login, shoot) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "viewer")
    assert page.locator(".harvester").first.locator(".module-card").count() == 4
    assert page.locator("button.start-full, button.start-daily, select.start-other").count() == 0
    assert page.inner_text("#user-role") == "viewer"
    shoot(page, "overview-viewer")
    # The API refuses a viewer whatever the page shows.
    answer = page.request.post(server.url + "/api/v1/modules/m1/sessions",
                               data={"kind": "full"})
    assert answer.status == 403
    assert not errors, errors


def _click_and_wait_job(page, button) -> None:
    """Click a button that starts a job; wait until the progress bar shows that job ended."""
    before = page.get_attribute("#progress", "data-job") or ""
    button.click()
    page.wait_for_function(
        "(before) => { const p = document.getElementById('progress');"
        " return p.dataset.job && p.dataset.job !== before"
        " && ['done', 'failed', 'cancelled', 'interrupted'].includes(p.dataset.state); }",
        arg=before, timeout=JOB_TIMEOUT_MS,
    )
    state = page.get_attribute("#progress", "data-state")
    assert state == "done", page.inner_text("#progress-label")


def _step_state(page, name: str) -> str:
    return page.get_attribute(f"#steps li[data-step='{name}']", "data-state") or ""


def _wait_step_state(page, name: str, states: tuple[str, ...]) -> None:
    page.wait_for_function(
        "([name, states]) => { const li = document.querySelector(`#steps li[data-step='${name}']`);"
        " return li && states.includes(li.dataset.state); }",
        arg=[name, list(states)], timeout=JOB_TIMEOUT_MS,
    )


def _open_step(page, name: str) -> None:
    page.evaluate("(n) => { location.hash = 'step=' + n; }", name)
    page.wait_for_selector(f"#wizard-root[data-step='{name}']")
    _wait_step_state(page, name, ("ready", "capturing", "done", "stale"))
    page.wait_for_timeout(300)


def _do_step(page, name: str, *, run_sequence: bool = True) -> None:
    """Open step `name`, run its automatic sequence if it has one, solve it, see it done."""
    _open_step(page, name)
    run = page.locator("#btn-run:not(.hidden)")
    if run_sequence and run.count() and run.is_enabled():
        _click_and_wait_job(page, run)
    solve = page.locator("#btn-solve:not(.hidden)")
    if solve.count():
        page.wait_for_function("() => !document.getElementById('btn-solve').disabled")
        if solve.get_attribute("data-solver"):
            _click_and_wait_job(page, solve)
        else:  # a step that only gathers is accepted at once
            solve.click()
    _wait_step_state(page, name, ("done",))
    print(f"step {name}: done")


def _publish(page) -> None:
    page.evaluate("document.getElementById('toast').classList.add('hidden')")
    page.click("#btn-publish")
    page.wait_for_function("() => document.getElementById('toast').textContent"
                           ".includes('Published version')")


def _step_shots(page, shoot, name: str) -> None:
    """The plots of a solved step render (plotly's SVG); the guides' screenshots."""
    if name in ("intrinsics", "stereo", "camera-to-world"):
        page.wait_for_selector("#coverage-plot .main-svg")
    if name in ("intrinsics", "stereo", "kinematic", "integration", "verification"):
        page.wait_for_selector("#results-plots .js-plotly-plot .main-svg", timeout=60_000)
    page.evaluate("window.scrollTo(0, 0)")
    page.wait_for_timeout(500)
    if name == "intrinsics":
        page.set_viewport_size({"width": 1280, "height": 1700})  # the live view and coverage
        page.wait_for_timeout(800)
        shoot(page, "wizard", readme=True, full_page=False)
        page.set_viewport_size({"width": 1280, "height": 900})
        shoot(page, "intrinsics-results", element=page.locator("#results-card"))
    elif name == "stereo":
        shoot(page, "stereo-step", readme=True, element=page.locator("#live-card"))
    elif name == "kinematic":
        shoot(page, "kinematic-measurements", readme=True,
              element=page.locator("#measurements-card"))
    elif name == "verification":
        page.wait_for_selector("#plot-arrows-before .main-svg", timeout=60_000)
        shoot(page, "plots", readme=True, element=page.locator("#results-card"))
        shoot(page, "error-arrows", readme=True, element=page.locator("#plot-arrows-after"))
        # the predicted accuracy map with its summary line and the dots drawn over it
        page.wait_for_selector("#plot-accuracy-map .main-svg .heatmaplayer", timeout=60_000)
        assert re.match(r"Predicted \d\.\d\d-\d\.\d\d mm \(1 std, 3D\)",
                        page.text_content("#accuracy-summary") or "")
        assert page.locator("#plot-accuracy-map .scatterlayer .point").count() >= 20
        shoot(page, "accuracy-map", readme=True,
              element=page.locator("#plot-accuracy-map").locator(".."))


@pytest.mark.timeout(1500)
def test_full_calibration_through_the_wizard(context, server, login, shoot) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "tech")
    shoot(page, "overview-before")
    page.locator(".module-card[data-module-id='m1'] button.start-full").click()
    page.wait_for_url(re.compile(r".*/sessions/\d+$"))
    page.wait_for_selector("body[data-loaded='1']")
    sid = int(page.url.rsplit("/", 1)[1])
    session = page.request.get(f"{server.url}/api/v1/sessions/{sid}").json()
    names = [s["name"] for s in session["steps"]]
    assert page.locator("#steps li").count() == len(names)
    assert [page.locator("#steps li").nth(i).get_attribute("data-step")
            for i in range(len(names))] == names
    first = names[0]
    assert _step_state(page, first) == session["steps"][0]["state"]

    # The live view refreshes, and Capture adds a view.
    page.wait_for_function("() => Number(document.getElementById('live-img').dataset.frames"
                           " || 0) >= 2", timeout=60_000)
    step_url = f"{server.url}/api/v1/sessions/{sid}/steps/{first}"
    before = len(page.request.get(step_url).json()["captures"])
    page.click("#btn-capture")
    page.wait_for_function(
        "(n) => document.querySelectorAll('#captures .capture-thumb').length > n", arg=before,
        timeout=60_000)
    assert len(page.request.get(step_url).json()["captures"]) == before + 1

    # A reload in the middle of the step comes back to it with its captures.
    page.reload()
    page.wait_for_selector("body[data-loaded='1']")
    assert page.get_attribute("#steps li.current", "data-step") == first
    assert page.locator("#captures .capture-thumb").count() == before + 1

    # Auto-capture: the simulated board holds still, so one view is taken, and no more
    # until the board has moved.
    page.check("#auto-capture")
    page.wait_for_function(
        "(n) => document.querySelectorAll('#captures .capture-thumb').length > n",
        arg=before + 1, timeout=60_000)
    page.uncheck("#auto-capture")
    page.wait_for_timeout(1500)
    assert len(page.request.get(step_url).json()["captures"]) == before + 2

    for name in names:
        try:
            _do_step(page, name)
        except Exception:
            shoot(page, f"failure-{name}")
            raise
        _step_shots(page, shoot, name)

    # The verification's plots: the before / after table and the error arrows.
    assert page.locator("#results-plots .js-plotly-plot .main-svg").count() >= 3

    # Publish, showing the difference from the current version.
    page.wait_for_selector("#publish-table")
    page.wait_for_function("() => !document.getElementById('btn-publish').disabled")
    _publish(page)
    calib = page.request.get(f"{server.url}/api/v1/modules/m1/calibration")
    assert calib.status == 200 and calib.json()["version"] >= 1
    _overview_shot(page, server, shoot, "overview-published", readme=False)
    assert not errors, errors


def _close_webgl_notice(frame, page) -> None:
    """Close viser's notice that WebGL runs in software (as it does in headless chromium)."""
    close = frame.locator("[class*='Notification-close'], [class*='notification'] button")
    if close.count():
        close.first.click()
        page.wait_for_timeout(500)


def _overview_shot(page, server, shoot, name: str, *, readme: bool) -> None:
    """The whole overview with the 3D view drawn: a viewport as tall as the page (a full-page
    capture resizes the view, and the WebGL canvas comes out blank)."""
    page.goto(server.url + "/")
    page.wait_for_selector("body[data-loaded='1']")
    page.frame_locator("#viser-slot-frame").locator("canvas").first.wait_for(timeout=60_000)
    height = page.evaluate("document.documentElement.scrollHeight")
    page.set_viewport_size({"width": 1280, "height": height})
    page.wait_for_timeout(5000)  # viser's first frames
    _close_webgl_notice(page.frame_locator("#viser-slot-frame"), page)
    shoot(page, name, readme=readme, full_page=False)
    page.set_viewport_size({"width": 1280, "height": 900})


def test_a_viewer_sees_the_wizard_without_controls(browser, server, login, shoot) -> None:
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    page = ctx.new_page()
    errors = _watch_errors(page)
    login(page, server, "viewer")
    sessions = page.request.get(server.url + "/api/v1/sessions?module_id=m1").json()
    if not sessions:
        pytest.skip("no session of m1 to look at (the full calibration test makes one)")
    page.goto(f"{server.url}/sessions/{sessions[-1]['id']}")
    page.wait_for_selector("body[data-loaded='1']")
    page.wait_for_selector("#steps li")
    controls = "#btn-run, #btn-solve, #btn-redo, #btn-capture, #btn-publish, #csv-import, " \
        "#measurements-save, #auto-capture, #cancel-job, #captures button"
    assert page.locator(controls).count() == 0
    assert page.locator("#csv-export").count() == 1  # reading is allowed
    shoot(page, "wizard-viewer")
    answer = page.request.post(
        f"{server.url}/api/v1/sessions/{sessions[-1]['id']}/steps/intrinsics/captures")
    assert answer.status == 403
    assert not errors, errors
    ctx.close()


@pytest.mark.timeout(900)
def test_daily_check_and_the_drift_chart(context, server, login, shoot) -> None:
    page = context.new_page()
    errors = _watch_errors(page)
    login(page, server, "tech")
    if page.request.get(server.url + "/api/v1/modules/m1/calibration").status != 200:
        pytest.skip("m1 has no published calibration (the full calibration test publishes one)")
    assert page.request.post(server.url + "/api/v1/sim/modules/m1/power-cycle").ok
    page.locator(".module-card[data-module-id='m1'] button.start-daily").click()
    page.wait_for_url(re.compile(r".*/sessions/\d+$"))
    page.wait_for_selector("body[data-loaded='1']")
    sid = int(page.url.rsplit("/", 1)[1])
    session = page.request.get(f"{server.url}/api/v1/sessions/{sid}").json()
    assert session["kind"] == "daily"
    drive, offsets = (s["name"] for s in session["steps"])
    _open_step(page, drive)
    # A reload while the arm drives: the page picks the running job's progress up again.
    page.click("#btn-run")
    page.wait_for_function("() => document.getElementById('progress').dataset.job")
    job_id = page.get_attribute("#progress", "data-job")
    page.reload()
    page.wait_for_selector(f"#wizard-root[data-step='{drive}']")
    page.wait_for_function(
        "(id) => { const p = document.getElementById('progress');"
        " return p.dataset.job === id && p.dataset.state === 'done'; }",
        arg=job_id, timeout=JOB_TIMEOUT_MS)
    # The deviations table: export as CSV, import it back (the same readings, source csv).
    page.wait_for_selector("#measurements tbody tr[data-key]")
    with page.expect_download() as got:
        page.click("#csv-export")
    csv_text = Path(got.value.path()).read_text()
    assert csv_text.splitlines()[0] == "key,dx_mm,dy_mm,source"
    rows = len(csv_text.splitlines()) - 1
    assert rows > 0
    page.wait_for_function(  # the table shows every dot of the CSV (once the step reloaded)
        "(n) => document.querySelectorAll('#measurements tbody tr[data-key]').length === n",
        arg=rows)
    upload = Path(got.value.path()).with_name("readings.csv")
    upload.write_text(csv_text)
    page.set_input_files("#csv-import", str(upload))
    page.wait_for_function("() => document.getElementById('toast').textContent"
                           ".includes('Imported')")
    page.wait_for_function("() => document.querySelector('#measurements tbody td:last-child')"
                           "?.textContent === 'csv'")
    _do_step(page, drive, run_sequence=False)
    _do_step(page, offsets)
    # Redo the offsets: back to be solved again.
    redo = page.locator("#btn-redo")
    redo.click()
    redo.click()  # the second press confirms
    _wait_step_state(page, offsets, ("ready", "capturing", "stale"))
    _do_step(page, offsets)
    page.wait_for_selector("#publish-table")
    # The guide's picture: the drift against its limit, better or not, the offsets that change.
    shoot(page, "daily-check", readme=True, element=page.locator("#publish-card"))
    if page.is_enabled("#btn-publish"):
        _publish(page)
    shoot(page, "daily-wizard", full_page=False)
    page.goto(server.url + "/modules/m1/history")
    page.wait_for_selector("body[data-loaded='1']")
    if page.request.get(server.url + "/api/v1/modules/m1/calibration").json().get("daily"):
        page.wait_for_selector("#drift-plot .main-svg")
    shoot(page, "history")
    _overview_shot(page, server, shoot, "overview", readme=True)  # with the drift found
    assert not errors, errors


def test_the_3d_view_loads_in_its_iframe(context, server, login, shoot) -> None:
    page = context.new_page()
    login(page, server, "tech")
    page.wait_for_selector("#viser-slot-frame")
    frame = page.frame_locator("#viser-slot-frame")
    frame.locator("canvas").first.wait_for(timeout=60_000)
    page.locator("#viser-slot").scroll_into_view_if_needed()
    page.wait_for_timeout(4000)  # viser's first frames
    _close_webgl_notice(frame, page)
    shoot(page, "viser", readme=True, element=page.locator("#viser-slot-frame"))
