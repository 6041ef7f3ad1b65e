"""The FastAPI app of the workbench: the scheduler API of FORMATS.md, the technician API for
modules, sessions, steps, captures, measurements, jobs, results and publishing, server-sent
events, the live view, and the pages of `frontend/`. `create_app(settings)` builds it."""
