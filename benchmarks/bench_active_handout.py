"""Hand-out latency, active against balanced, in one run against live servers.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_active_handout.py \\
        [--trajectories 2000 --bands 4 --filled 0.0] [--annotators 1,20] \\
        [--duration 15 --warmup 3 --repeats 2]

Builds one SQLite database with ``benchmarks/load_setup.py`` (``--trajectories``
with video rows, random bands 0..``--bands``-1, ``--filled`` of them at K
labels already), then for each concurrency in ``--annotators`` and each repeat
starts ``planit serve`` on a fresh copy of it twice, once with
``PLANIT_CROWD_ASSIGNMENT=balanced`` and once ``active`` (the order alternates
between repeats, so a drift of the machine falls on both), and drives the same
annotator sequence (``benchmarks/load_crowd.py``: session, then hand-out and
label per task; the same worker ids) for ``--duration`` counted seconds. Prints
the hand-out p50 and p99 of each run, the median p50 per policy and the ratio
active / balanced (issue 16 asks for at most 1.5). Then, in-process on the
template, the hand-out query alone (``assignment.least_loaded``, regular pool,
K = 3) ``--query-calls`` times per policy: its median, without HTTP; and the
same on a copy set to the end of an active campaign, where the active scan
passes over the most rows: every regular trajectory at K but those of the
highest band, at K - 1 (loads written directly, for this timing only).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from load_crowd import quantile, run_load

REPO = Path(__file__).resolve().parent.parent
POLICIES = ("balanced", "active")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def build(database: Path, args: argparse.Namespace) -> None:
    """The template database, by load_setup.py."""
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "load_setup.py"),
            "--database-url",
            f"sqlite:///{database}",
            "--trajectories",
            str(args.trajectories),
            "--bands",
            str(args.bands),
            "--filled",
            str(args.filled),
            "--seed",
            str(args.seed),
        ],
        check=True,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def serve(database: Path, var_dir: Path, policy: str, port: int) -> subprocess.Popen[bytes]:
    """``planit serve`` (one process) on ``database`` under ``policy``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
    env.update(
        PYTHONPATH=str(REPO),
        PLANIT_DATABASE_URL=f"sqlite:///{database}",
        PLANIT_VAR_DIR=str(var_dir),
        PLANIT_MEDIA_ROOT=str(var_dir / "media"),
        PLANIT_RATE_LIMITS="off",
        PLANIT_LOG_LEVEL="WARNING",
        PLANIT_CROWD_ASSIGNMENT=policy,
    )
    return subprocess.Popen(
        [sys.executable, "-m", "worker.cli", "serve", "--port", str(port), "--workers", "1"],
        env=env,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
    )


def one_run(
    template: Path, work: Path, policy: str, annotators: int, run: str, args: argparse.Namespace
) -> list[float]:
    """The hand-out latencies (s) of one server under ``policy``."""
    database = work / f"{policy}.db"
    shutil.copyfile(template, database)
    port = free_port()
    process = serve(database, work / f"var-{policy}", policy, port)
    try:
        load = argparse.Namespace(
            url=f"http://127.0.0.1:{port}",
            annotators=annotators,
            duration=args.duration,
            warmup=args.warmup,
            timeout=60.0,
            wait=60.0,
            client="lean",
        )
        tally, _ = asyncio.run(run_load(load, run))
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=30)
    errors = sum(tally.errors.values())
    if errors:
        print(f"    ({policy}: {errors} errors: {dict(tally.errors)})")
    return tally.latencies["handout"]


def query_only(template: Path, calls: int, *, endgame: int | None = None) -> dict[str, float]:
    """Median seconds of the regular pool's hand-out query per policy, in-process;
    with ``endgame`` (the highest band) on the loads of a campaign's end."""
    from sqlalchemy import text

    from app.db import build_engine, build_session_factory
    from app.services import assignment
    from app.settings import Settings

    engine = build_engine(Settings(database_url=f"sqlite:///{template}"), name="bench-active")
    factory = build_session_factory(engine)
    times: dict[str, list[float]] = {p: [] for p in POLICIES}
    try:
        with factory() as session:
            if endgame is not None:
                session.execute(
                    text(
                        "UPDATE trajectory_loads SET load = CASE WHEN band = :top THEN 2 "
                        "ELSE 3 END WHERE NOT is_gold"
                    ),
                    {"top": endgame},
                )
                session.commit()
            for i in range(calls):
                for policy in POLICIES if i % 2 == 0 else POLICIES[::-1]:
                    started = time.perf_counter()
                    chosen = assignment.least_loaded(
                        session, 10**6 + i, gold=False, below=3, active=policy == "active"
                    )
                    times[policy].append(time.perf_counter() - started)
                    assert chosen is not None
    finally:
        engine.dispose()
    return {p: statistics.median(v) for p, v in times.items()}


def main() -> None:
    """Build, serve, drive, and print the hand-out p50 per policy and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trajectories", type=int, default=2000)
    parser.add_argument("--bands", type=int, default=4)
    parser.add_argument("--filled", type=float, default=0.0, help="share already at K labels")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--annotators", default="1,20", help="concurrencies, comma-separated (empty: none)"
    )
    parser.add_argument("--duration", type=float, default=15.0, help="counted seconds per run")
    parser.add_argument("--warmup", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=2, help="runs per policy and concurrency")
    parser.add_argument("--query-calls", type=int, default=2000, help="0: skip the query timing")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="planit-active-") as tmp:
        work = Path(tmp)
        template = work / "template.db"
        build(template, args)
        for annotators in (int(a) for a in args.annotators.split(",") if a):
            p50s: dict[str, list[float]] = {p: [] for p in POLICIES}
            for repeat in range(args.repeats):
                run = f"bench{annotators}r{repeat}"  # the same worker ids for both policies
                order = POLICIES if repeat % 2 == 0 else POLICIES[::-1]
                for policy in order:
                    started = time.perf_counter()
                    values = one_run(template, work, policy, annotators, run, args)
                    p50, p99 = quantile(values, 0.5), quantile(values, 0.99)
                    p50s[policy].append(p50)
                    print(
                        f"C={annotators:3d} {policy:8s} run {repeat + 1}: hand-out n={len(values)} "
                        f"p50 {p50:.2f} ms p99 {p99:.2f} ms "
                        f"({time.perf_counter() - started:.0f} s)",
                        flush=True,
                    )
            medians = {p: statistics.median(v) for p, v in p50s.items()}
            print(
                f"C={annotators:3d} median hand-out p50: balanced {medians['balanced']:.2f} ms, "
                f"active {medians['active']:.2f} ms, "
                f"active / balanced {medians['active'] / medians['balanced']:.2f}",
                flush=True,
            )
        if args.query_calls:
            query = query_only(template, args.query_calls)
            print(
                f"query only ({args.query_calls} calls each): balanced "
                f"{1e6 * query['balanced']:.0f} us, active {1e6 * query['active']:.0f} us, "
                f"active / balanced {query['active'] / query['balanced']:.2f}"
            )
            shutil.copyfile(template, work / "endgame.db")
            end = query_only(work / "endgame.db", args.query_calls, endgame=args.bands - 1)
            print(
                f"query only, campaign's end: balanced {1e6 * end['balanced']:.0f} us, "
                f"active {1e6 * end['active']:.0f} us, "
                f"active / balanced {end['active'] / end['balanced']:.2f}"
            )


if __name__ == "__main__":
    main()
