"""A database for the crowd load generator: N trajectories with (fake) video rows, fast.

    PYTHONPATH=. .venv/bin/python benchmarks/load_setup.py \\
        --database-url sqlite:///var/load.db --trajectories 20000 [--gold 50 --rooms 20] \\
        [--bands 4 --seed 0] [--filled 0.9 --k 3]

Migrates an empty database (it refuses one that holds trajectories), adds
``--rooms`` generated rooms and ``--trajectories`` straight-line trajectories
spread over them, each with a video row of 2.1 s at 10 fps that points at no
file (as ``tests/crowd_fixtures.py`` does: the hand-out and the label service
read only a video's fps and frame count), and makes the last ``--gold`` of them
gold (one bad reference segment). No rendering: 20,000 trajectories take
seconds. Then run ``benchmarks/load_crowd.py`` against a server on that database.

``--bands B`` gives every trajectory a random informativeness band 0..B-1
(seeded by ``--seed``), as the learn job does after scoring, for the active
hand-out (``PLANIT_CROWD_ASSIGNMENT=active``). ``--filled F`` gives that share
of the regular trajectories ``--k`` crowd labels already (from one annotator
of its own), a campaign near its end.
"""

from __future__ import annotations

import argparse
import random
import time

from sqlalchemy import func, insert, select, update

from app import migrate
from app.db import build_engine, build_session_factory, transaction
from app.models import (
    Annotator,
    AnnotatorSource,
    GoldSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    Trajectory,
    TrajectoryLoad,
    Video,
)
from app.services import world
from app.settings import Settings
from planit.dataset import generate_rooms

FPS = 10.0
N_FRAMES = 21  # frame_count(2.0 s, 10 fps): the video lasts 2.1 s
DURATION_S = 2.0
BATCH = 2000


def trajectory_rows(room_ids: list[str], n: int) -> list[dict[str, object]]:
    """``n`` straight 1 m trajectories, round-robin over the rooms."""
    steps = [i / 10 for i in range(21)]
    return [
        {
            "id": f"load-{i:06d}",
            "environment_id": room_ids[i % len(room_ids)],
            "waypoints": [[1.0 + 0.5 * t, 1.0, 0.0, t] for t in steps],
            "duration_s": DURATION_S,
            "length_m": 1.0,
            "speed_mps": 0.5,
            "source": "load",
        }
        for i in range(n)
    ]


def video_row(trajectory_id: str) -> dict[str, object]:
    """A video row for a file that is not there."""
    return {
        "trajectory_id": trajectory_id,
        "path": f"videos/{trajectory_id}.webm",
        "poster_path": None,
        "fps": FPS,
        "duration_s": N_FRAMES / FPS,
        "n_frames": N_FRAMES,
        "width": 160,
        "height": 120,
        "codec": "vp8",
        "size_bytes": 1,
        "sha256": "0" * 64,
    }


def main() -> None:
    """Build the database the arguments describe and print what it holds."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--database-url", required=True)
    parser.add_argument("--trajectories", type=int, default=2000)
    parser.add_argument("--gold", type=int, default=50, help="how many of them are gold")
    parser.add_argument("--rooms", type=int, default=20)
    parser.add_argument("--bands", type=int, default=1, help="random bands 0..B-1 (1: all 0)")
    parser.add_argument("--seed", type=int, default=0, help="of the bands and of --filled")
    parser.add_argument(
        "--filled", type=float, default=0.0, help="share of regular trajectories at K labels"
    )
    parser.add_argument("--k", type=int, default=3, help="the labels --filled gives each")
    args = parser.parse_args()
    started = time.perf_counter()
    settings = Settings(database_url=args.database_url)
    engine = build_engine(settings, name="planit-load-setup")
    migrate.upgrade(engine)
    factory = build_session_factory(engine)
    with transaction(factory) as session:
        if session.scalar(select(func.count()).select_from(Trajectory)):
            raise SystemExit(f"{args.database_url} already holds trajectories: use an empty one")
        per_category = max(1, -(-args.rooms // 2))  # bedrooms and living rooms
        rooms = generate_rooms(per_category, per_category, seed=5)[: args.rooms]
        world.add_environments(session, rooms)
        rows = trajectory_rows([r.id for r in rooms], args.trajectories)
        for at in range(0, len(rows), BATCH):
            batch = rows[at : at + BATCH]
            session.execute(insert(Trajectory), batch)
            session.execute(insert(Video), [video_row(str(r["id"])) for r in batch])
        gold = [str(r["id"]) for r in rows[len(rows) - args.gold :]] if args.gold else []
        if gold:
            session.execute(
                insert(GoldSegment),
                [
                    {"trajectory_id": t, "start_s": 0.5, "end_s": 1.5, "label": SegmentLabel.bad}
                    for t in gold
                ],
            )
        rng = random.Random(args.seed)
        if args.bands > 1:
            session.execute(  # an ORM bulk UPDATE by primary key
                update(TrajectoryLoad),
                [{"trajectory_id": r["id"], "band": rng.randrange(args.bands)} for r in rows],
            )
        regular = [str(r["id"]) for r in rows[: len(rows) - args.gold]]
        filled = rng.sample(regular, round(args.filled * len(regular)))
        if filled:
            importer = Annotator(source=AnnotatorSource.generic, external_id="load-setup-filled")
            session.add(importer)
            session.flush()
            session.execute(
                insert(LabelSubmission),
                [
                    {
                        "client_submission_id": f"filled-{t}-{i}",
                        "annotator_id": importer.id,
                        "trajectory_id": t,
                        "source": LabelSource.crowd,
                    }
                    for t in filled
                    for i in range(args.k)
                ],
            )
    engine.dispose()
    print(
        f"{args.database_url}: {len(rooms)} rooms, {args.trajectories} trajectories with video "
        f"rows, {len(gold)} gold, bands 0..{args.bands - 1}, {len(filled)} with {args.k} labels, "
        f"in {time.perf_counter() - started:.1f} s"
    )


if __name__ == "__main__":
    main()
