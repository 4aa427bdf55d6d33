"""Latency of the researchers' API against a live uvicorn (issue 12's targets).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_api.py [--repeats 200 --rooms 30]

Builds a throwaway SQLite database holding a 6 m x 6 m living room with 4
activities (the hand-made test room, squared; ``--rooms`` copies of it under
different ids, so each copy's first cost map is a cold one) and a model learned
as the service learns one (planit.planning.simulated_model, with presence),
serves it with uvicorn in a child process, and prints p50/p95 of:

* ``GET /api/v1/environments/{id}/costmap?resolution=0.05`` (JSON), cold (the
  first request for each copy: computed) and warm (repeated: from the cache);
  target p50 <= 30 ms;
* ``POST /api/v1/cost`` with 200 waypoints; target p50 <= 10 ms;
* ``POST /api/v1/plan`` between the room's 4 farthest-apart endpoint pairs at weight 5:
  the grid plan's latency, and RRT*'s J over the grid optimum's J after 1 s and after
  5 s (targets <= 1.1 and <= 1.2).

Times are wall-clock per request from an ``httpx`` client on the same machine
(keep-alive), so they include HTTP, JSON and the database lookups.
"""

from __future__ import annotations

import argparse
import copy
import functools
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
COSTMAP_TARGET_MS = 30.0
COST_TARGET_MS = 10.0
N_WAYPOINTS = 200
#: Issue 12's targets for RRT*'s cost over the grid optimum, by time limit (s).
RRT_TARGETS = {1.0: 1.1, 5.0: 1.2}


def _serve(port: int) -> None:
    """Child process: uvicorn serving the app of the environment's settings."""
    import uvicorn

    from app.main import create_app

    app = create_app()
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")


def square_room(room_id: str) -> dict[str, object]:
    from tests.world_fixtures import base_spec

    spec = copy.deepcopy(base_spec())
    spec.update(id=room_id, name=f"Bench room {room_id}")
    spec["room"] = {"outline": [[0, 0], [6, 0], [6, 6], [0, 6]]}
    return spec


def seed(database_url: str, var: Path, n_rooms: int) -> tuple[list[str], str]:
    """The rooms' ids, and an API key whose rate limit the benchmark cannot reach."""
    from app import migrate
    from app.db import build_engine, build_session_factory, transaction
    from app.services import api_keys
    from app.services.world import add_environments
    from app.settings import Settings
    from planit.dataset import EnvironmentRecord
    from planit.planning.simulated_model import learned_on_living_rooms
    from planit.world.spec import EnvironmentSpec
    from tests.research_fixtures import store_model

    settings = Settings(database_url=database_url, var_dir=var, media_root=var / "media")
    engine = build_engine(settings, name="bench-seed")
    migrate.upgrade(engine)
    factory = build_session_factory(engine)
    ids = [f"bench-{i:03d}" for i in range(n_rooms)]
    records = [
        EnvironmentRecord(id=i, spec=EnvironmentSpec.model_validate(square_room(i))) for i in ids
    ]
    assert len(records[0].spec.activities) == 4
    with transaction(factory) as session:
        add_environments(session, records)
    # A model learned as the service learns one (with presence: one more instance per person).
    store_model(factory, learned_on_living_rooms(8, seed=0))
    with transaction(factory) as session:
        key = api_keys.create(session, "bench", rate_limit_per_minute=10**6).plaintext
    engine.dispose()
    return ids, key


def percentiles(ms: list[float]) -> str:
    q = np.percentile(ms, [50, 95])
    return f"p50 {q[0]:6.1f} ms  p95 {q[1]:6.1f} ms  (n={len(ms)})"


def timed(send: Callable[[], httpx.Response]) -> float:
    start = time.perf_counter()
    response = send()
    elapsed = (time.perf_counter() - start) * 1000
    if response.status_code != 200:
        raise SystemExit(f"{response.request.url}: {response.status_code} {response.text[:300]}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--rooms", type=int, default=30, help="copies, for cold cost maps")
    parser.add_argument("--serve", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        _serve(args.serve)
        return

    from tests.helpers import free_port

    with tempfile.TemporaryDirectory(prefix="planit-bench-") as tmp:
        var = Path(tmp) / "var"
        database_url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        ids, key = seed(database_url, var, args.rooms)
        port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
        env.update(
            PLANIT_DATABASE_URL=database_url,
            PLANIT_VAR_DIR=str(var),
            PLANIT_MEDIA_ROOT=str(var / "media"),
            PYTHONPATH=str(REPO_ROOT),
        )
        server = subprocess.Popen(
            [sys.executable, __file__, "--serve", str(port)], env=env, cwd=REPO_ROOT
        )
        base = f"http://127.0.0.1:{port}"
        try:
            auth = {"Authorization": f"Bearer {key}"}  # reads are open, but rate-limited
            with httpx.Client(base_url=base, timeout=30, headers=auth) as client:
                for _ in range(300):
                    try:
                        if client.get("/healthz").status_code == 200:
                            break
                    except httpx.TransportError:
                        time.sleep(0.1)
                run(client, ids, args.repeats)
        finally:
            server.terminate()
            server.wait(timeout=30)


def plan_ratios(client: httpx.Client, room: str, n_queries: int) -> None:
    """``POST /api/v1/plan``: RRT*'s J against the grid optimum's, after 1 s and 5 s."""
    from benchmarks.bench_planning import queries
    from planit.world.spec import EnvironmentSpec

    spec = EnvironmentSpec.model_validate(client.get(f"/api/v1/environments/{room}").json()["spec"])
    ratios: dict[float, list[float]] = {1.0: [], 5.0: []}
    grid_ms: list[float] = []
    for start, goal in queries(spec, n_queries):
        body = {"environment_id": room, "start": start.tolist(), "goal": goal.tolist(), "weight": 5}
        began = time.perf_counter()
        grid = client.post("/api/v1/plan", json={**body, "planner": "grid"})
        grid_ms.append((time.perf_counter() - began) * 1000)
        if grid.status_code != 200:
            print(f"plan {start.round(2)} -> {goal.round(2)}: {grid.status_code}, skipped")
            continue
        for limit in ratios:
            rrt = client.post(
                "/api/v1/plan",
                json={**body, "planner": "rrtstar", "time_limit_s": limit, "seed": 0},
            )
            if rrt.status_code == 200:
                ratios[limit].append(rrt.json()["cost"] / grid.json()["cost"])
    print(f"plan grid (weight 5), {len(grid_ms)} queries: {percentiles(grid_ms)}")
    for limit, r in ratios.items():
        if r:
            print(
                f"plan rrtstar {limit:g} s: J / J_grid median {statistics.median(r):.3f}, "
                f"worst {max(r):.3f} (n={len(r)})   target <= {RRT_TARGETS[limit]}"
            )


def run(client: httpx.Client, ids: list[str], repeats: int) -> None:
    url = "/api/v1/environments/{}/costmap"
    params = {"resolution": 0.05}
    client.get("/api/v1/environments")  # the first request opens the database connection
    cold = [timed(functools.partial(client.get, url.format(i), params=params)) for i in ids[1:]]
    first = client.get(url.format(ids[0]), params=params).json()
    warm = [timed(lambda: client.get(url.format(ids[0]), params=params)) for _ in range(repeats)]
    t = np.linspace(0, 1, N_WAYPOINTS)[:, None]
    path = (np.array([0.5, 0.5]) + t * np.array([5.0, 5.0])).tolist()
    body = {"environment_id": ids[0], "waypoints": path}
    client.post("/api/v1/cost", json=body)
    cost = [timed(lambda: client.post("/api/v1/cost", json=body)) for _ in range(repeats)]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(
        f"room: 6 m x 6 m, 4 activities, {len(first['instances'])} instances; "
        f"grid {first['width']} x {first['height']} at 5 cm"
    )
    print(f"cores visible: {cores}")
    print(f"costmap 5 cm json, cold: {percentiles(cold)}")
    print(f"costmap 5 cm json, warm: {percentiles(warm)}   target p50 <= {COSTMAP_TARGET_MS} ms")
    print(f"cost, {N_WAYPOINTS} waypoints: {percentiles(cost)}   target p50 <= {COST_TARGET_MS} ms")
    print(
        "medians vs targets: costmap cold "
        f"{statistics.median(cold) / COSTMAP_TARGET_MS:.2f}x, warm "
        f"{statistics.median(warm) / COSTMAP_TARGET_MS:.2f}x; cost "
        f"{statistics.median(cost) / COST_TARGET_MS:.2f}x"
    )
    plan_ratios(client, ids[0], n_queries=4)


if __name__ == "__main__":
    main()
