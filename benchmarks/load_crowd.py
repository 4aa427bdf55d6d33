"""Load generator: N concurrent annotators play the real sequence against a live server.

    PLANIT_RATE_LIMITS=off planit serve ...        # the server, on a database from load_setup.py
    PYTHONPATH=. .venv/bin/python benchmarks/load_crowd.py --url http://127.0.0.1:8000 \\
        --annotators 200 --duration 30 --database-url sqlite:///var/load.db

Each annotator loops: ``POST /api/v1/crowd/sessions`` (a new ``worker_id``),
then per task ``GET /api/v1/crowd/progress`` (the hand-out) and ``POST
/api/v1/labels`` with two valid segments over the video, until the session is
complete, then a new session. No new call starts after ``--duration`` seconds;
those in flight finish. Prints throughput (acknowledged labels per second),
p50/p99 per call type, errors by status, and, with ``--database-url``, the
labels acknowledged (201) against those stored, recounted from the database,
and any stored twice (the same assignment or annotator and trajectory).

The server must run with ``PLANIT_RATE_LIMITS=off``: every annotator comes from
one address. ``--warmup`` seconds of load run first and are not counted.

``--client lean`` (the default) talks HTTP/1.1 through :mod:`lean_http`, one
keep-alive connection per annotator; ``--client httpx`` uses httpx, which
costs several times more CPU per request, CPU the server then lacks when both
share a machine. The generator prints its own CPU time per request, so a run
shows how much of the machine it took.
"""

from __future__ import annotations

import argparse
import asyncio
import secrets
import statistics
import sys
import time
from collections import Counter
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lean_http import LeanConnection, LeanHTTPError

CALLS = ("session", "handout", "label")


@dataclass
class Tally:
    """What the annotators saw, from the start of the counted period."""

    counting: bool = False
    latencies: dict[str, list[float]] = field(default_factory=lambda: {c: [] for c in CALLS})
    errors: Counter[str] = field(default_factory=Counter)
    acknowledged: set[str] = field(default_factory=set)
    acknowledged_all: set[str] = field(default_factory=set)  # warm-up included
    replayed: int = 0
    no_task: int = 0
    #: The generator's own CPU seconds over the counted period.
    cpu_s: float = 0.0

    def record(self, call: str, seconds: float) -> None:
        """One call's latency, if the counted period has begun."""
        if self.counting:
            self.latencies[call].append(seconds)

    def error(self, call: str, what: str) -> None:
        """One failed call (any status but the expected one, or a transport error)."""
        if self.counting:
            self.errors[f"{call} {what}"] += 1


def segments(duration_s: float) -> list[dict[str, object]]:
    """Two labelled stretches that cover the video: bad then good."""
    half = round(duration_s / 2, 3)
    return [
        {"start_s": 0.0, "end_s": half, "label": "bad"},
        {"start_s": half, "end_s": round(duration_s, 3), "label": "good"},
    ]


class Answer(Protocol):
    """What the annotator loop reads of an answer (httpx's Response and LeanResponse)."""

    @property
    def status_code(self) -> int: ...

    @property
    def headers(self) -> Any: ...

    def json(self) -> Any: ...


#: ``send(method, path, json_body, headers)``: one request on the annotator's connection.
Send = Callable[[str, str, object, dict[str, str] | None], Awaitable[Answer]]


async def timed(tally: Tally, call: str, request: Awaitable[Answer]) -> Answer | None:
    """Await ``request`` and record its latency; None (and an error) on a transport error."""
    started = time.perf_counter()
    try:
        response = await request
    except (httpx.HTTPError, LeanHTTPError) as exc:
        tally.error(call, type(exc).__name__)
        return None
    tally.record(call, time.perf_counter() - started)
    return response


async def annotator(send: Send, index: int, run: str, stop_at: float, tally: Tally) -> None:
    """One annotator's loop of sessions until ``stop_at`` (perf_counter seconds)."""
    n_session = 0
    while time.perf_counter() < stop_at:
        n_session += 1
        worker = f"{run}-{index:04d}-{n_session:04d}"
        started = await timed(
            tally,
            "session",
            send("POST", "/api/v1/crowd/sessions", {"consent": True, "worker_id": worker}, None),
        )
        if started is None or started.status_code != 201:
            if started is not None:
                tally.error("session", str(started.status_code))
            await asyncio.sleep(0.5)
            continue
        auth = {"Authorization": f"Bearer {started.json()['token']}"}
        while time.perf_counter() < stop_at:
            got = await timed(tally, "handout", send("GET", "/api/v1/crowd/progress", None, auth))
            if got is None or got.status_code != 200:
                if got is not None:
                    tally.error("handout", str(got.status_code))
                await asyncio.sleep(0.5)
                break
            progress = got.json()
            task = progress.get("task")
            if task is None:
                if not progress["completed"]:
                    if tally.counting:
                        tally.no_task += 1
                    await asyncio.sleep(1.0)  # nothing to hand out now: the pool is used up
                break  # session complete: a new one
            submission_id = f"{run}-{secrets.token_hex(8)}"
            body = {
                "client_submission_id": submission_id,
                "assignment_id": task["assignment_id"],
                "trajectory_id": task["trajectory_id"],
                "segments": segments(float(task["video"]["duration_s"])),
            }
            sent = await timed(tally, "label", send("POST", "/api/v1/labels", body, auth))
            if sent is None or sent.status_code != 201:
                if sent is not None:
                    tally.error("label", str(sent.status_code))
                break
            tally.acknowledged_all.add(submission_id)
            if tally.counting:
                tally.acknowledged.add(submission_id)
                tally.replayed += sent.headers.get("idempotent-replayed") == "true"


def stored(database_url: str, run: str) -> tuple[set[str], int, int]:
    """This run's stored submission ids, and how many assignments or (annotator,
    trajectory) pairs hold more than one of them."""
    from sqlalchemy import create_engine, func, select

    from app.models import LabelSubmission

    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            mine = LabelSubmission.client_submission_id.startswith(f"{run}-")
            ids = set(conn.scalars(select(LabelSubmission.client_submission_id).where(mine)))
            twice_assignment = conn.scalar(
                select(func.count()).select_from(
                    select(LabelSubmission.assignment_id)
                    .where(mine, LabelSubmission.assignment_id.is_not(None))
                    .group_by(LabelSubmission.assignment_id)
                    .having(func.count() > 1)
                    .subquery()
                )
            )
            twice_pair = conn.scalar(
                select(func.count()).select_from(
                    select(LabelSubmission.annotator_id, LabelSubmission.trajectory_id)
                    .where(mine)
                    .group_by(LabelSubmission.annotator_id, LabelSubmission.trajectory_id)
                    .having(func.count() > 1)
                    .subquery()
                )
            )
    finally:
        engine.dispose()
    return ids, int(twice_assignment or 0), int(twice_pair or 0)


def quantile(values: list[float], q: float) -> float:
    """The ``q`` quantile of ``values`` in milliseconds (nearest rank)."""
    ordered = sorted(values)
    return 1000 * ordered[min(len(ordered) - 1, max(0, round(q * len(ordered)) - 1))]


async def run_load(args: argparse.Namespace, run: str) -> tuple[Tally, float]:
    """Drive the annotators; returns the tally and the counted period's length (s)."""
    if args.client == "httpx":
        limits = httpx.Limits(
            max_connections=args.annotators, max_keepalive_connections=args.annotators
        )
        async with httpx.AsyncClient(
            base_url=args.url, timeout=args.timeout, limits=limits
        ) as client:

            async def send(
                method: str, path: str, body: object, headers: dict[str, str] | None
            ) -> Answer:
                return await client.request(method, path, json=body, headers=headers)

            return await _drive(args, run, [send] * args.annotators)
    connections = [LeanConnection(args.url, args.timeout) for _ in range(args.annotators)]
    try:
        return await _drive(args, run, [_lean_send(c) for c in connections])
    finally:
        for connection in connections:
            await connection.close()


def _lean_send(connection: LeanConnection) -> Send:
    async def send(method: str, path: str, body: object, headers: dict[str, str] | None) -> Answer:
        return await connection.request(method, path, json_body=body, headers=headers)

    return send


async def _wait_for_health(args: argparse.Namespace, send: Send) -> None:
    """Wait up to ``--wait`` seconds for ``/healthz`` to answer 200 (a server starting)."""
    give_up = time.perf_counter() + args.wait
    while True:
        try:
            health = await send("GET", "/healthz", None, None)
            if health.status_code == 200:
                return
            problem = f"answered {health.status_code}"
        except (httpx.HTTPError, LeanHTTPError) as exc:
            problem = f"failed: {exc}"
        if time.perf_counter() > give_up:
            raise SystemExit(f"{args.url}/healthz {problem} (waited {args.wait:.0f} s)")
        await asyncio.sleep(0.5)


async def _drive(args: argparse.Namespace, run: str, senders: list[Send]) -> tuple[Tally, float]:
    tally = Tally()
    await _wait_for_health(args, senders[0])
    begin = time.perf_counter()
    stop_at = begin + args.warmup + args.duration
    workers = [
        asyncio.create_task(annotator(send, i, run, stop_at, tally))
        for i, send in enumerate(senders)
    ]
    await asyncio.sleep(args.warmup)
    tally.counting = True
    counted_from = time.perf_counter()
    cpu_from = time.process_time()
    await asyncio.gather(*workers)
    tally.cpu_s = time.process_time() - cpu_from
    return tally, time.perf_counter() - counted_from


def arguments() -> argparse.ArgumentParser:
    """The command line of the load generator; the drills build their load from it too."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--annotators", type=int, default=200)
    parser.add_argument("--duration", type=float, default=30.0, help="counted seconds")
    parser.add_argument("--warmup", type=float, default=3.0, help="uncounted seconds first")
    parser.add_argument("--timeout", type=float, default=60.0, help="per request, seconds")
    parser.add_argument(
        "--wait", type=float, default=60.0, help="seconds to wait for the server's /healthz"
    )
    parser.add_argument("--database-url", help="the server's database, to recount what is stored")
    parser.add_argument(
        "--client", choices=("lean", "httpx"), default="lean", help="the HTTP client (see above)"
    )
    return parser


def main() -> None:
    """Run the load and print what it measured."""
    args = arguments().parse_args()
    run = f"load{secrets.token_hex(3)}"
    tally, elapsed = asyncio.run(run_load(args, run))
    n_ack = len(tally.acknowledged)
    print(f"run {run}: {args.annotators} annotators for {elapsed:.1f} s against {args.url}")
    print(f"throughput: {n_ack / elapsed:.1f} labels/s ({n_ack} acknowledged)")
    for call in CALLS:
        values = tally.latencies[call]
        if values:
            print(
                f"  {call:8s} n={len(values):6d}  p50 {quantile(values, 0.5):8.1f} ms  "
                f"p99 {quantile(values, 0.99):8.1f} ms  "
                f"mean {1000 * statistics.mean(values):.1f} ms"
            )
    n_calls = sum(len(v) for v in tally.latencies.values())
    print(
        f"load generator ({args.client}): {tally.cpu_s:.1f} CPU s counted, "
        f"{1000 * tally.cpu_s / max(n_calls, 1):.2f} ms per call"
    )
    errors = sum(tally.errors.values())
    print(f"errors: {errors}" + "".join(f"\n  {k}: {v}" for k, v in sorted(tally.errors.items())))
    print(f"no task available (pool used up): {tally.no_task}; replayed answers: {tally.replayed}")
    if args.database_url:
        ids, twice_assignment, twice_pair = stored(args.database_url, run)
        acked = tally.acknowledged_all
        print(
            f"warm-up included: acknowledged {len(acked)}, stored {len(ids)} "
            f"(stored = acknowledged: {ids == acked}; acknowledged, not stored: "
            f"{len(acked - ids)}; stored, not acknowledged: {len(ids - acked)})"
        )
        print(
            f"duplicates: {twice_assignment} assignments and {twice_pair} "
            "annotator-trajectory pairs stored twice"
        )


if __name__ == "__main__":
    main()
