"""Job handlers by kind. Each takes a :class:`JobContext` and returns a JSON-able result.

Handlers must be idempotent: a job whose worker died is run again from the
start, so outputs are written to a temporary file and renamed into place, and
rows are inserted at most once per job. What other readers see (the current
model, a video row) is returned as an :class:`Outcome`'s effects, which the
runner commits with the job's completion while it still holds the lease.

Each handler first checks its payload against its kind's model
(:mod:`app.services.job_payloads`), as :func:`app.services.jobs.enqueue` did: a
bad one raises :class:`~app.services.job_payloads.InvalidPayload`, and the
runner fails the job for good before any work starts.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from typing import Any

from app.services import data_jobs, learning, model_evaluation, videos
from app.services.errors import Invalid, NotFound
from app.services.job_payloads import (
    DatasetFolderPayload,
    EvaluateModelPayload,
    GenerateRoomsPayload,
    LearnPayload,
    P,
    PingPayload,
    RenderVideoPayload,
    SampleTrajectoriesPayload,
    parse,
)
from app.services.jobs import Outcome
from worker.runner import FollowUp, Handler, JobContext


class PingFailure(RuntimeError):
    pass


def _payload(ctx: JobContext, model: type[P]) -> P:
    return parse(ctx.job.kind, model, ctx.payload)


def ping(ctx: JobContext) -> Mapping[str, Any]:
    """Diagnostic job that proves the loop.

    Payload (all optional): ``sleep_s`` to hold the job that long; ``fail_attempts``
    to fail the first N attempts (retries and backoff); ``append_to``, a file to
    which one line ``<job id> <worker id> <attempt>`` is appended when the job
    succeeds, so a test can count how often each job really ran.
    """
    payload = _payload(ctx, PingPayload)
    if payload.sleep_s > 0:
        time.sleep(payload.sleep_s)
    if ctx.job.attempts <= payload.fail_attempts:
        raise PingFailure(f"ping asked to fail attempt {ctx.job.attempts}")
    append_to = payload.append_to
    if append_to:
        line = f"{ctx.job.id} {ctx.worker_id} {ctx.job.attempts}\n".encode()
        # One O_APPEND write per line: concurrent workers never interleave.
        fd = os.open(append_to, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
        finally:
            os.close(fd)
    return {"pong": True, "worker": ctx.worker_id, "attempt": ctx.job.attempts}


def render_video(ctx: JobContext) -> Outcome:
    """Render ``payload["trajectory_id"]``'s video and poster (nothing if already good);
    the video row is written with the job's completion."""
    payload = _payload(ctx, RenderVideoPayload)
    outcome, effects = videos.render(ctx.session_factory, ctx.settings, payload.trajectory_id)
    return Outcome(outcome.as_result(), effects)


def learn(ctx: JobContext) -> Mapping[str, Any] | Outcome:
    """Refit the model from every label and publish its heatmaps; the switch to it
    (current model, heatmap rows, learned marks) commits with the job's completion."""
    _payload(ctx, LearnPayload)
    try:
        return learning.prepare(ctx.session_factory, ctx.settings, job_id=ctx.job.id)
    except learning.NothingToLearn as exc:
        return {"skipped": str(exc)}


def evaluate_model(ctx: JobContext) -> Mapping[str, Any]:
    """Score ``payload["model_version_id"]`` on the labels and store it on the version."""
    version_id = _payload(ctx, EvaluateModelPayload).model_version_id
    try:
        result = model_evaluation.evaluate_version(ctx.session_factory, version_id)
    except (NotFound, Invalid) as exc:  # a retry would fail the same way
        return {"skipped": str(exc)}
    splits = result["splits"]
    return {
        "model_version": version_id,
        **{f"{s}_trajectories": splits[s]["n_trajectories"] for s in splits},
    }


def generate_rooms(ctx: JobContext) -> Mapping[str, Any]:
    """Generate and store rooms: ``{"bedrooms": N, "living_rooms": M, "seed": S}``.

    Progress is rooms generated; a rerun stores only the rooms not yet stored.
    """
    p = _payload(ctx, GenerateRoomsPayload)
    outcome = data_jobs.generate_rooms(
        ctx.session_factory,
        p.bedrooms,
        p.living_rooms,
        p.seed,
        progress=ctx.progress,
        skip_existing=True,
    )
    return {"stored": len(outcome.stored), "already_there": len(outcome.already_there)}


def sample_trajectories(ctx: JobContext) -> Mapping[str, Any]:
    """Sample ``per_env`` trajectories (``seed``) in every room without any; progress is rooms."""
    p = _payload(ctx, SampleTrajectoriesPayload)
    outcome = data_jobs.sample_trajectories(
        ctx.session_factory, p.per_env, p.seed, progress=ctx.progress
    )
    return {"rooms": outcome.rooms, "trajectories": outcome.trajectories, "short": outcome.short}


def import_dataset(ctx: JobContext) -> Mapping[str, Any]:
    """Import the dataset folder ``path`` (under PLANIT_DATASETS_DIR): all of it or nothing."""
    path = _payload(ctx, DatasetFolderPayload).path
    return data_jobs.import_from(ctx.session_factory, ctx.settings, path, progress=ctx.progress)


def export_dataset(ctx: JobContext) -> Mapping[str, Any]:
    """Export the whole dataset into the folder ``path`` (under PLANIT_DATASETS_DIR)."""
    path = _payload(ctx, DatasetFolderPayload).path
    return data_jobs.export_to(ctx.session_factory, ctx.settings, path, progress=ctx.progress)


HANDLERS: dict[str, Handler] = {
    "ping": ping,
    "render_video": render_video,
    "learn": learn,
    "evaluate_model": evaluate_model,
    "generate_rooms": generate_rooms,
    "sample_trajectories": sample_trajectories,
    "import_dataset": import_dataset,
    "export_dataset": export_dataset,
}

#: After a learn, labels that arrived while it ran ask for the next one.
FOLLOW_UPS: dict[str, FollowUp] = {"learn": learning.request_relearn}
