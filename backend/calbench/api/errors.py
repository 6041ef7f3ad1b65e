"""The one place calbench's errors become HTTP answers: a CalbenchError keeps its message and
gets its class's `http_status` (errors.py); a request FastAPI cannot parse gets 422 with the
field and the problem in one sentence. Nothing a user sends produces a 500 with a traceback."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from calbench.errors import CalbenchError


def _where(loc: tuple) -> str:
    return ".".join(str(p) for p in loc if p not in ("body",)) or "request"


def install(app: FastAPI) -> None:
    """Register the handlers on `app`."""

    @app.exception_handler(CalbenchError)
    async def calbench_error(request: Request, exc: CalbenchError) -> JSONResponse:
        return JSONResponse({"detail": str(exc), "error": type(exc).__name__},
                            status_code=exc.http_status)

    @app.exception_handler(OverflowError)
    async def overflow_error(request: Request, exc: OverflowError) -> JSONResponse:
        # a number too large for the database (an id past 64 bits): the request's, not ours
        return JSONResponse({"detail": f"a number in the request is out of range ({exc})",
                             "error": "InvalidInputError"}, status_code=422)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        parts = [f"{_where(tuple(e.get('loc', ())))}: {e.get('msg', 'invalid')}"
                 for e in errors[:3]]
        return JSONResponse({"detail": "; ".join(parts) or "invalid request",
                             "error": "InvalidInputError"}, status_code=422)
