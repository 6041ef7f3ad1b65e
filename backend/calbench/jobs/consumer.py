"""Running the queue: threads inside the server, or a `calbench worker` process.

The embedded consumer is huey's own `Consumer` with thread workers, minus its signal handlers
(the server owns the process's signals, and handlers can only be set from the main thread).
`run_worker` is a whole process: it brings the schema to head, recovers jobs its host's dead
processes left running, and consumes until SIGINT or SIGTERM.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable

from huey import Huey
from huey.consumer import Consumer
from sqlalchemy import Engine, update

from calbench.jobs.context import JOBS
from calbench.jobs.queue import HOST, INSTANCE, make_huey, recover_interrupted
from calbench.settings import Settings
from calbench.store.db import init_db, make_engine
from calbench.store.models import utcnow

log = logging.getLogger(__name__)

# an idle worker polls huey's SQLite queue with a back-off up to this (Redis blocks instead)
MAX_POLL_S = 0.5


class _ThreadConsumer(Consumer):
    """huey's consumer without signal handlers, for threads inside another program."""

    def _set_signal_handlers(self) -> None:
        pass


class EmbeddedConsumer:
    """Solver threads consuming `huey` inside this process; `stop()` ends them."""

    def __init__(self, huey: Huey, workers: int, engine: Engine | None = None) -> None:
        self.huey = huey
        self.engine = engine
        self._consumer = _ThreadConsumer(
            huey,
            workers=workers,
            periodic=False,
            initial_delay=0.02,
            max_delay=MAX_POLL_S,
            check_worker_health=False,
        )

    def start(self) -> EmbeddedConsumer:
        """Start the worker threads; returns self."""
        self._consumer.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop taking jobs and wait up to `timeout` s for the running ones; those still running
        then are marked interrupted (their threads die with the process)."""
        self._consumer.stop_flag.set()
        # the scheduler thread schedules nothing here (no periodic tasks): it is not waited for
        for _, thread in self._consumer.worker_threads:
            thread.join(timeout)
        if self.engine is not None:
            _interrupt_own(self.engine)


def _interrupt_own(engine: Engine) -> None:
    mine = f"{HOST}:{os.getpid()}:{INSTANCE}:%"
    with engine.begin() as conn:
        conn.execute(
            update(JOBS)
            .where(JOBS.c.state == "running", JOBS.c.worker.like(mine))
            .values(state="interrupted", finished_at=utcnow(), message="interrupted: shut down")
        )


def start_embedded_consumer(
    huey: Huey, workers: int = 1, *, engine: Engine | None = None
) -> EmbeddedConsumer:
    """Start `workers` solver threads on `huey` in this process and return their handle;
    `engine`, when given, lets `stop()` mark the jobs it abandons interrupted."""
    return EmbeddedConsumer(huey, workers, engine).start()


def run_worker(
    settings: Settings,
    *,
    workers: int = 1,
    register_solvers: Callable[[], None] | None = None,
) -> None:
    """`calbench worker`: solve jobs from the shared queue in this process until SIGINT or
    SIGTERM. `register_solvers` registers the solvers first (the cli passes the workflow's)."""
    if register_solvers is not None:
        register_solvers()
    engine = make_engine(settings.db_url)
    init_db(engine)
    recovered = recover_interrupted(engine, settings.job_stale_after_s)
    if recovered:
        log.warning("marked %d abandoned job(s) interrupted", len(recovered))
    huey = make_huey(settings, engine=engine)
    consumer = Consumer(huey, workers=workers, periodic=False, max_delay=MAX_POLL_S)
    consumer.run()
    # SIGTERM does not wait for running solves: say so in their rows rather than leave them
    # running until their heartbeat goes stale
    _interrupt_own(engine)
