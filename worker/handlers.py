"""Job handlers by kind. Each takes a :class:`JobContext` and returns a JSON-able result.

Handlers must be idempotent: a job whose worker died is run again from the
start, so outputs are written to a temporary file and renamed into place, and
rows are inserted at most once per job.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import Any

from app.services import learning, model_evaluation, videos
from app.services.errors import Invalid, NotFound
from worker.runner import FollowUp, Handler, JobContext


class PingFailure(RuntimeError):
    pass


def ping(ctx: JobContext) -> Mapping[str, Any]:
    """Diagnostic job that proves the loop.

    Payload (all optional): ``sleep_s`` to hold the job that long; ``fail_attempts``
    to fail the first N attempts (retries and backoff); ``append_to``, a file to
    which one line ``<job id> <worker id> <attempt>`` is appended when the job
    succeeds, so a test can count how often each job really ran.
    """
    payload = ctx.payload
    sleep_s = float(payload.get("sleep_s", 0.0))
    if sleep_s > 0:
        time.sleep(sleep_s)
    if ctx.job.attempts <= int(payload.get("fail_attempts", 0)):
        raise PingFailure(f"ping asked to fail attempt {ctx.job.attempts}")
    append_to = payload.get("append_to")
    if append_to:
        line = f"{ctx.job.id} {ctx.worker_id} {ctx.job.attempts}\n".encode()
        # One O_APPEND write per line: concurrent workers never interleave.
        fd = os.open(append_to, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
        finally:
            os.close(fd)
    return {"pong": True, "worker": ctx.worker_id, "attempt": ctx.job.attempts}


def render_video(ctx: JobContext) -> Mapping[str, Any]:
    """Render ``payload["trajectory_id"]``'s video and poster (nothing if already good)."""
    outcome = videos.render_trajectory(
        ctx.session_factory, ctx.settings, ctx.payload["trajectory_id"]
    )
    return outcome.as_result()


def learn(ctx: JobContext) -> Mapping[str, Any]:
    """Refit the model from every label, publish its heatmaps, make it current."""
    try:
        return learning.learn(ctx.session_factory, ctx.settings, job_id=ctx.job.id)
    except learning.NothingToLearn as exc:
        return {"skipped": str(exc)}


def evaluate_model(ctx: JobContext) -> Mapping[str, Any]:
    """Score ``payload["model_version_id"]`` on the labels and store it on the version."""
    version_id = int(ctx.payload["model_version_id"])
    try:
        result = model_evaluation.evaluate_version(ctx.session_factory, version_id)
    except (NotFound, Invalid) as exc:  # a retry would fail the same way
        return {"skipped": str(exc)}
    splits = result["splits"]
    return {
        "model_version": version_id,
        **{f"{s}_trajectories": splits[s]["n_trajectories"] for s in splits},
    }


HANDLERS: dict[str, Handler] = {
    "ping": ping,
    "render_video": render_video,
    "learn": learn,
    "evaluate_model": evaluate_model,
}

#: After a learn, labels that arrived while it ran ask for the next one.
FOLLOW_UPS: dict[str, FollowUp] = {"learn": learning.request_relearn}
