"""Fault drills: kill an API process, restart PostgreSQL, kill a worker mid-job.

    PYTHONPATH=. .venv/bin/python benchmarks/drills.py api-kill \\
        --database-url postgresql+psycopg://postgres@127.0.0.1:5432/postgres
    PYTHONPATH=. .venv/bin/python benchmarks/drills.py pg-restart \\
        --database-url postgresql+psycopg://postgres@127.0.0.1:5432/postgres [--outage 3]
    PYTHONPATH=. .venv/bin/python benchmarks/drills.py worker-kill [--database-url URL]

Each drill builds a fresh database (on PostgreSQL a new database ``planit_drill_…``
on the given server, dropped at the end; on SQLite a file in a temporary
directory), runs real ``planit`` processes against it, and prints what it checked.

- ``api-kill``: ``planit serve --workers 2`` under the load generator's traffic
  (``benchmarks/load_crowd.py``, fewer annotators); one server process is
  SIGKILLed; uvicorn starts a new one. Checks: nothing acknowledged is lost,
  nothing stored twice, the API answers again.
- ``pg-restart``: the same load while PostgreSQL is stopped for ``--outage``
  seconds and started again (``pg_ctlcluster``: the whole local cluster, so
  every other client of that server sees the outage too). A probe calls
  ``/api/v1/models`` and ``/readyz`` every 0.2 s. Checks: every answer while
  it is down is 503 with ``Retry-After`` (no 500, no hang: the slowest call is
  printed), the API recovers by itself, acknowledged = stored.
- ``worker-kill``: two rooms, their trajectories; ``render_video`` jobs for all
  of them; worker A is SIGKILLed while a video's temporary file is being
  written, worker B finishes; then simulated labels and a ``learn``, worker C
  SIGKILLed in the middle of it, worker D finishes. Checks: one video row per
  trajectory, each file complete (size and sha256 of its row) and served as such
  under ``/media``, no row naming a temporary file; exactly one current model
  and it is the newest fit.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import hashlib
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
from sqlalchemy import create_engine, func, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.pool import NullPool

sys.path.insert(0, str(Path(__file__).resolve().parent))
import load_crowd  # the load generator beside this file

REPO = Path(__file__).resolve().parent.parent
PLANIT = [sys.executable, "-m", "worker.cli"]


# --- plumbing ------------------------------------------------------------------------------


@contextlib.contextmanager
def fresh_database(base_url: str | None, workdir: Path) -> Iterator[str]:
    """A new empty database: ``planit_drill_<hex>`` on ``base_url``'s server, or SQLite."""
    if base_url is None or base_url.startswith("sqlite"):
        yield base_url or f"sqlite:///{workdir / 'drill.db'}"
        return
    name = f"planit_drill_{secrets.token_hex(4)}"
    admin = create_engine(base_url, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield make_url(base_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def environment(database_url: str, workdir: Path, **extra: str) -> dict[str, str]:
    """Environment for the drill's ``planit`` processes."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
    env.update(
        PLANIT_DATABASE_URL=database_url,
        PLANIT_VAR_DIR=str(workdir / "var"),
        PLANIT_MEDIA_ROOT=str(workdir / "var" / "media"),
        PLANIT_RATE_LIMITS="off",
        PLANIT_LOG_LEVEL="WARNING",
        PYTHONPATH=str(REPO),
        PYTHONUNBUFFERED="1",
    )
    env.update(extra)
    return env


def planit(env: dict[str, str], *args: str) -> str:
    """Run one ``planit`` command to the end; its output."""
    done = subprocess.run(
        [*PLANIT, *args], env=env, cwd=REPO, capture_output=True, text=True, check=False
    )
    if done.returncode:
        raise SystemExit(f"planit {' '.join(args)} failed:\n{done.stdout}{done.stderr}")
    return done.stdout


def spawn(env: dict[str, str], log: Path, *args: str) -> subprocess.Popen[bytes]:
    """Start a ``planit`` process, its output into ``log``."""
    with log.open("ab") as out:
        return subprocess.Popen(
            [*PLANIT, *args], env=env, cwd=REPO, stdout=out, stderr=subprocess.STDOUT
        )


def stop(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM, then SIGKILL after 15 s."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def free_port() -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def wait_for(predicate: Callable[[], bool], timeout_s: float, what: str, step: float = 0.1) -> None:
    """Poll ``predicate`` until true; exit with ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(step)


def print_log_tails(workdir: Path, lines: int = 40) -> None:
    """The last ``lines`` lines of every log the drill's processes wrote under ``workdir``."""
    for log in sorted(workdir.rglob("*.log")):
        tail = log.read_text(errors="replace").splitlines()[-lines:]
        print(f"--- the last {len(tail)} lines of {log.name}")
        print("\n".join(tail))


def server_processes(pid: int) -> list[int]:
    """The live uvicorn worker processes under ``pid`` (its ``multiprocessing`` spawn
    children, not the resource tracker, not zombies), from Linux ``/proc``."""
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            for child in (task / "children").read_text().split():
                proc = Path(f"/proc/{child}")
                with contextlib.suppress(OSError):
                    alive = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
                    if alive and b"spawn_main" in (proc / "cmdline").read_bytes():
                        found.append(int(child))
    return sorted(found)


def serving(url: str) -> bool:
    """``/readyz`` answers 200."""
    try:
        return httpx.get(f"{url}/readyz", timeout=2.0).status_code == 200
    except httpx.HTTPError:
        return False


# --- load with a fault -----------------------------------------------------------------------


@dataclass
class Probe:
    """Answers of a steady probe: (seconds since start, path, status or error, Retry-After,
    latency s)."""

    answers: list[tuple[float, str, str, str | None, float]] = field(default_factory=list)

    async def run(self, url: str, stop_at: float, began: float) -> None:
        """Call ``/api/v1/models`` and ``/readyz`` every 0.2 s until ``stop_at``."""
        async with httpx.AsyncClient(base_url=url, timeout=30.0) as client:
            while time.perf_counter() < stop_at:
                for path in ("/api/v1/models", "/readyz"):
                    t0 = time.perf_counter()
                    try:
                        r = await client.get(path)
                        what, retry = str(r.status_code), r.headers.get("retry-after")
                    except httpx.HTTPError as exc:
                        what, retry = type(exc).__name__, None
                    now = time.perf_counter()
                    self.answers.append((t0 - began, path, what, retry, now - t0))
                await asyncio.sleep(0.2)

    def summary(self) -> None:
        """Print the answers by status, the 503 window and the slowest call."""
        counts = Counter((path, what, retry) for _t, path, what, retry, _s in self.answers)
        print("probe answers (path, status, Retry-After): count")
        for (path, what, retry), n in sorted(counts.items()):
            print(f"  {path:16s} {what:22s} {retry or '-':>3s}: {n}")
        down = [t for t, _p, what, _r, _s in self.answers if what == "503"]
        if down:
            print(f"  503 from t={min(down):.1f} s to t={max(down):.1f} s")
        slow = max(self.answers, key=lambda a: a[4])
        print(
            f"  slowest probe call: {slow[4] * 1000:.0f} ms "
            f"({slow[1]} {slow[2]} at t={slow[0]:.1f} s)"
        )


async def load_with_fault(
    url: str, annotators: int, duration: float, fault: Callable[[], None], fault_at: float
) -> tuple[load_crowd.Tally, str, Probe, float]:
    """The load generator for ``duration`` s with ``fault`` run (in a thread) at ``fault_at``."""
    run = f"drill{secrets.token_hex(3)}"
    # From the load generator's own parser, so an option it gains has its default here.
    # httpx: a killed server process drops connections, which httpx reopens.
    load = {"url": url, "annotators": annotators, "duration": duration, "warmup": 0}
    argv = [f"--{name}={value}" for name, value in load.items()]
    args = load_crowd.arguments().parse_args([*argv, "--timeout=60", "--client=httpx"])
    probe = Probe()
    began = time.perf_counter()

    async def fault_later() -> None:
        await asyncio.sleep(fault_at)
        print(f"t={time.perf_counter() - began:.1f} s: fault")
        await asyncio.to_thread(fault)
        print(f"t={time.perf_counter() - began:.1f} s: fault over")

    (tally, elapsed), _, _ = await asyncio.gather(
        load_crowd.run_load(args, run),
        fault_later(),
        probe.run(url, began + duration, began),
    )
    return tally, run, probe, elapsed


def report_load(tally: load_crowd.Tally, run: str, database_url: str, elapsed: float) -> bool:
    """Print the load's outcome and the stored recount; True when nothing was lost or doubled."""
    n_ack = len(tally.acknowledged_all)
    print(f"load {run}: {n_ack} labels acknowledged in {elapsed:.1f} s")
    for call in load_crowd.CALLS:
        values = tally.latencies[call]
        if values:
            print(
                f"  {call:8s} n={len(values):5d} p50 {load_crowd.quantile(values, 0.5):7.1f} ms"
                f"  p99 {load_crowd.quantile(values, 0.99):7.1f} ms"
                f"  max {1000 * max(values):7.1f} ms"
            )
    print(
        "errors by call and status: "
        + (", ".join(f"{k}: {v}" for k, v in sorted(tally.errors.items())) or "none")
    )
    ids, twice_assignment, twice_pair = load_crowd.stored(database_url, run)
    lost = tally.acknowledged_all - ids
    print(
        f"acknowledged {n_ack}, stored {len(ids)}; acknowledged but not stored: {len(lost)}; "
        f"stored but not acknowledged (the answer was lost with the fault): "
        f"{len(ids - tally.acknowledged_all)}"
    )
    print(f"stored twice: {twice_assignment} assignments, {twice_pair} annotator-trajectory pairs")
    no_500 = not any(k.endswith(" 500") for k in tally.errors)
    print(f"no 500 answered: {no_500}")
    return not lost and not twice_assignment and not twice_pair and no_500


def serve(env: dict[str, str], workdir: Path, workers: int) -> tuple[subprocess.Popen[bytes], str]:
    """Start ``planit serve --workers N`` and wait until it is ready."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = spawn(
        env, workdir / "serve.log", "serve", "--port", str(port), "--workers", str(workers)
    )
    wait_for(lambda: serving(url), 120, "the server")
    if workers > 1:
        wait_for(lambda: len(server_processes(server.pid)) >= workers, 60, "the server processes")
    return server, url


def prepare_load_database(database_url: str, trajectories: int) -> None:
    """The load generator's database (``benchmarks/load_setup.py``)."""
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "load_setup.py"),
            "--database-url",
            database_url,
            "--trajectories",
            str(trajectories),
        ],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        check=True,
    )


# --- the drills ------------------------------------------------------------------------------


def drill_api_kill(args: argparse.Namespace, workdir: Path) -> bool:
    """SIGKILL one of ``planit serve --workers 2``'s processes under load."""
    with fresh_database(args.database_url, workdir) as url:
        prepare_load_database(url, args.trajectories)
        env = environment(url, workdir)
        server, api = serve(env, workdir, args.workers)
        try:
            before = server_processes(server.pid)
            victim: list[int] = []

            def kill_one() -> None:
                pid = before[0] if before else server.pid
                victim.append(pid)
                os.kill(pid, signal.SIGKILL)
                if pid != server.pid:
                    wait_for(
                        lambda: (
                            len([c for c in server_processes(server.pid) if c != pid])
                            >= args.workers
                        ),
                        60,
                        "uvicorn to replace the killed process",
                    )

            print(f"server processes {before}; SIGKILL one of them under load")
            tally, run, probe, elapsed = asyncio.run(
                load_with_fault(api, args.annotators, args.duration, kill_one, args.fault_at)
            )
            after = server_processes(server.pid)
            print(f"killed {victim[0]}; server processes now {after}")
            ok = report_load(tally, run, url, elapsed)
            probe.summary()
            up = serving(api)
            print(f"the API answers after the drill: {up}")
            return ok and up
        finally:
            stop(server)


def postgres_cluster() -> tuple[str, str]:
    """The local PostgreSQL cluster: (version, name)."""
    versions = sorted(os.listdir("/etc/postgresql"))
    return versions[-1], "main"


def drill_pg_restart(args: argparse.Namespace, workdir: Path) -> bool:
    """Stop PostgreSQL for ``--outage`` seconds under load, then start it again."""
    if not args.database_url or not args.database_url.startswith("postgresql"):
        raise SystemExit("pg-restart needs --database-url of the local PostgreSQL server")
    version, cluster = postgres_cluster()
    with fresh_database(args.database_url, workdir) as url:
        prepare_load_database(url, args.trajectories)
        env = environment(url, workdir)
        server, api = serve(env, workdir, args.workers)
        try:

            def outage() -> None:
                ctl = ["pg_ctlcluster", "--skip-systemctl-redirect", version, cluster]
                t0 = time.monotonic()
                subprocess.run([*ctl, "stop", "-m", "fast"], check=True)
                print(f"  PostgreSQL stopped in {time.monotonic() - t0:.1f} s")
                time.sleep(args.outage)
                t1 = time.monotonic()
                subprocess.run([*ctl, "start"], check=True)
                print(
                    f"  PostgreSQL started in {time.monotonic() - t1:.1f} s; "
                    f"down {time.monotonic() - t0:.1f} s in all"
                )

            print(f"PostgreSQL {version}/{cluster} stopped for {args.outage:.0f} s under load")
            tally, run, probe, elapsed = asyncio.run(
                load_with_fault(api, args.annotators, args.duration, outage, args.fault_at)
            )
            ok = report_load(tally, run, url, elapsed)
            probe.summary()
            bad = [a for a in probe.answers if a[2] not in ("200", "503")]
            no_retry = [
                a for a in probe.answers if a[2] == "503" and a[1] != "/readyz" and not a[3]
            ]
            saw_503 = any(a[2] == "503" for a in probe.answers)
            slowest = max(a[4] for a in probe.answers)
            print(
                f"probe: only 200 or 503: {not bad}; every API 503 has Retry-After: "
                f"{not no_retry}; a 503 seen: {saw_503}; slowest {slowest:.2f} s"
            )
            up = serving(api)
            print(f"the API answers after the drill, without a restart: {up}")
            return ok and not bad and not no_retry and saw_503 and up and slowest < 10
        finally:
            stop(server)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def drill_worker_kill(args: argparse.Namespace, workdir: Path) -> bool:
    """SIGKILL a worker mid-render and mid-learn; a second worker finishes both."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.models import Job, JobStatus, ModelVersion, Trajectory, Video
    from app.settings import Settings

    with fresh_database(args.database_url, workdir) as url:
        lease = "3"
        env = environment(
            url,
            workdir,
            PLANIT_JOB_LEASE_S=lease,
            PLANIT_JOB_POLL_S="0.2",
            PLANIT_LEARN_DELAY_S="0",
            PLANIT_LOG_LEVEL="INFO",
        )
        media = workdir / "var" / "media"
        planit(env, "db", "upgrade")
        planit(env, "envs", "generate", "--bedrooms", "1", "--living-rooms", "1")
        planit(env, "trajectories", "sample", "--per-env", str(args.per_env))
        planit(env, "render", "--all", "--enqueue")
        engine = create_engine(url)

        def n_jobs(kind: str, *states: JobStatus) -> int:
            with engine.connect() as conn:
                return int(
                    conn.scalar(
                        select(func.count())
                        .select_from(Job)
                        .where(Job.kind == kind, Job.status.in_(states))
                    )
                    or 0
                )

        def temporaries() -> list[Path]:
            return sorted(media.rglob(".*.tmp*"))

        # Render: kill worker A while a temporary video file is being written.
        a = spawn(env, workdir / "worker-a.log", "worker")
        wait_for(lambda: bool(temporaries()) or a.poll() is not None, 120, "a render", 0.01)
        partial = temporaries()
        a.kill()
        a.wait()
        with engine.connect() as conn:
            running = conn.execute(
                select(Job.id, Job.payload).where(
                    Job.kind == "render_video", Job.status == JobStatus.running
                )
            ).all()
            done_before = conn.scalar(
                select(func.count())
                .select_from(Job)
                .where(Job.kind == "render_video", Job.status == JobStatus.done)
            )
        print(
            f"render: SIGKILL worker A while writing {[p.name for p in partial]}; "
            f"jobs running then {[(j, p['trajectory_id']) for j, p in running]}, "
            f"{done_before} done before"
        )
        t0 = time.monotonic()
        b = spawn(env, workdir / "worker-b.log", "worker")

        def renders_finished() -> bool:
            return not n_jobs("render_video", JobStatus.queued, JobStatus.running)

        wait_for(renders_finished, 180, "worker B to finish the renders", 0.2)
        print(
            f"worker B finished the renders {time.monotonic() - t0:.1f} s after the kill "
            f"(lease {lease} s)"
        )
        stop(b)
        ok = True
        with engine.connect() as conn:
            n_traj = conn.scalar(select(func.count()).select_from(Trajectory))
            per = conn.execute(
                select(Video.trajectory_id, func.count()).group_by(Video.trajectory_id)
            ).all()
            rows = conn.execute(
                select(Video.trajectory_id, Video.path, Video.size_bytes, Video.sha256)
            ).all()
            states = Counter(
                (str(s), n)
                for s, n in conn.execute(
                    select(Job.status, Job.attempts).where(Job.kind == "render_video")
                ).all()
            )
        once = len(per) == n_traj and all(n == 1 for _t, n in per)
        print(f"render jobs (status, attempts): {dict(states)}")
        print(f"{n_traj} trajectories, {len(rows)} video rows; one row per trajectory: {once}")
        settings = Settings(database_url=url, var_dir=workdir / "var", media_root=media)
        intact = served = named_final = True
        with TestClient(create_app(settings)) as client:
            for _t, path, size, sha in rows:
                file = media / path
                intact &= file.exists() and file.stat().st_size == size and _sha256(file) == sha
                named_final &= ".tmp" not in path
                got = client.get(f"/media/{path}")
                served &= got.status_code == 200 and hashlib.sha256(got.content).hexdigest() == sha
        left = temporaries()
        print(
            f"every row's file complete (size and sha256): {intact}; served under /media "
            f"as stored: {served}; no row names a temporary file: {named_final}"
        )
        print(
            f"temporary files left on disk by the killed worker (no row names them): "
            f"{[p.name for p in left]}"
        )
        ok &= once and intact and served and named_final

        # Learn: kill worker C in the middle of a learn.
        planit(env, "crowd", "simulate", "--annotators", "6", "--labels-per-trajectory", "3")
        if not n_jobs("learn", JobStatus.queued):
            planit(env, "jobs", "enqueue", "learn")
        c = spawn(env, workdir / "worker-c.log", "worker")

        def learning() -> bool:
            return bool(n_jobs("learn", JobStatus.running))

        wait_for(learning, 120, "worker C to start the learn", 0.05)
        time.sleep(args.learn_kill_after)
        with engine.connect() as conn:
            versions_then = conn.execute(
                select(ModelVersion.id, ModelVersion.is_current).order_by(ModelVersion.id)
            ).all()
        c.kill()
        c.wait()
        phase = (
            "while publishing: its fit was stored, not yet current"
            if versions_then and not any(cur for _v, cur in versions_then)
            else "during the fit: no version stored yet"
        )
        print(
            f"learn: SIGKILL worker C {args.learn_kill_after:.1f} s into the learn, {phase} "
            f"(versions (id, current) then: {[tuple(v) for v in versions_then]})"
        )
        t0 = time.monotonic()
        d = spawn(env, workdir / "worker-d.log", "worker")

        def learns_finished() -> bool:
            return not n_jobs("learn", JobStatus.queued, JobStatus.running)

        wait_for(learns_finished, 240, "worker D to finish the learn", 0.2)
        print(f"worker D finished the learn {time.monotonic() - t0:.1f} s after the kill")
        stop(d)
        with engine.connect() as conn:
            versions = conn.execute(
                select(ModelVersion.id, ModelVersion.job_id, ModelVersion.is_current).order_by(
                    ModelVersion.id
                )
            ).all()
            learn_jobs = conn.execute(
                select(Job.id, Job.status, Job.attempts).where(Job.kind == "learn")
            ).all()
        engine.dispose()
        current = [v for v, _j, cur in versions if cur]
        newest = max((v for v, _j, _c in versions), default=None)
        print(f"learn jobs (id, status, attempts): {[(i, str(s), n) for i, s, n in learn_jobs]}")
        print(f"model versions (id, job, current): {[tuple(v) for v in versions]}")
        one_current = len(current) == 1 and current[0] == newest
        print(f"exactly one current model and it is the newest fit: {one_current}")
        return ok and one_current


def main() -> None:
    """Run the drill the arguments name and print PASS or FAIL."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("drill", choices=("api-kill", "pg-restart", "worker-kill"))
    parser.add_argument("--database-url", help="PostgreSQL server (a fresh database is made)")
    parser.add_argument("--annotators", type=int, default=40)
    parser.add_argument("--duration", type=float, default=15.0, help="seconds of load")
    parser.add_argument("--fault-at", type=float, default=5.0, help="seconds into the load")
    parser.add_argument("--workers", type=int, default=2, help="server processes")
    parser.add_argument("--trajectories", type=int, default=500)
    parser.add_argument("--outage", type=float, default=3.0, help="pg-restart: seconds down")
    parser.add_argument("--per-env", type=int, default=3, help="worker-kill: trajectories/room")
    parser.add_argument("--learn-kill-after", type=float, default=0.5)
    args = parser.parse_args()
    drills = {
        "api-kill": drill_api_kill,
        "pg-restart": drill_pg_restart,
        "worker-kill": drill_worker_kill,
    }
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="planit-drill-") as tmp:
        ok = False
        try:
            ok = drills[args.drill](args, Path(tmp))
        finally:
            if not ok:  # a failed drill shows what its processes logged before it goes
                print_log_tails(Path(tmp))
    print(f"{args.drill}: {'PASS' if ok else 'FAIL'} in {time.perf_counter() - started:.0f} s")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
