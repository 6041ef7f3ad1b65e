"""The pages of the hand-eye sessions and the lab test, in the workbench's style (shells of
`frontend/templates` drawn by their scripts from the API, as api/pages.py's):

    GET /sessions/{sid}/handeye   a hand-eye session: the live overlay, gathering by
                                  configurations (run, resume, the running mean error) and by
                                  observation (log, the scripted operator), the refusals, the
                                  frame-by-frame review (drop with a reason, re-measure),
                                  solve, the train / held-out plot, publish
    GET /sessions/{sid}/labtest   a lab test: run it, the report, the errors over the fruit
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from calbench.api.pages import _page

router = APIRouter(include_in_schema=False)


@router.get("/sessions/{sid}/handeye", response_class=HTMLResponse)
def handeye_page(request: Request, sid: int) -> HTMLResponse:
    """Hand-eye session `sid`'s page (module docstring)."""
    return _page(request, "handeye.html", page="handeye", session_id=sid)


@router.get("/sessions/{sid}/labtest", response_class=HTMLResponse)
def labtest_page(request: Request, sid: int) -> HTMLResponse:
    """Lab test session `sid`'s page (module docstring)."""
    return _page(request, "labtest.html", page="labtest", session_id=sid)
