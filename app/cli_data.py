"""``planit envs``, ``planit trajectories`` and ``planit data``: rooms, paths and datasets."""

from __future__ import annotations

from pathlib import Path

import click
from sqlalchemy import func, select

from app.cli_support import one_transaction, session_factory, writing
from app.db import transaction
from app.models import Environment, EnvironmentCategory, Trajectory
from app.services import data_jobs, datasets, simulation, videos, world
from app.settings import get_settings
from planit.dataset import DatasetError, EnvironmentRecord, generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from planit.world.draw import draw_environment, write_png


@click.group()
def envs() -> None:
    """Generate, list and draw environments (rooms)."""


#: The most rooms of each kind one ``envs generate`` makes: all are held in memory until
#: one final transaction.
MAX_GENERATED_ROOMS = 10_000


@envs.command("generate")
@click.option(
    "--bedrooms", default=0, show_default=True, type=click.IntRange(0, MAX_GENERATED_ROOMS)
)
@click.option(
    "--living-rooms", default=0, show_default=True, type=click.IntRange(0, MAX_GENERATED_ROOMS)
)
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--free-standing-seats",
    "free_standing_seats",
    default=0.0,
    show_default=True,
    type=click.FloatRange(0.0, 1.0),
    metavar="P",
    help="Probability that a living room also gets an armchair or sofa standing free in "
    "the floor, facing the TV, with someone watching from it (0: the default rooms).",
)
def envs_generate(bedrooms: int, living_rooms: int, seed: int, free_standing_seats: float) -> None:
    """Generate rooms with people busy in them and store them."""
    if bedrooms + living_rooms == 0:
        raise click.UsageError("nothing to generate: pass --bedrooms N and/or --living-rooms M")
    try:
        with (
            click.progressbar(length=bedrooms + living_rooms, label="generating rooms") as bar,
            session_factory() as factory,
        ):
            rooms = data_jobs.generate_rooms(
                factory,
                bedrooms,
                living_rooms,
                seed,
                free_standing_seat=free_standing_seats,
                progress=lambda _done, _total: bar.update(1),
            ).stored
    except world.AlreadyExists as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"stored {len(rooms)} rooms")
    _echo_activity_means(rooms)


def _echo_activity_means(rooms: list[EnvironmentRecord]) -> None:
    by_category: dict[str, list[int]] = {}
    for room in rooms:
        by_category.setdefault(room.spec.category, []).append(len(room.spec.activities))
    for category, counts in sorted(by_category.items()):
        mean = sum(counts) / len(counts)
        click.echo(
            f"mean activities per {category.replace('_', ' ')}: {mean:.2f} ({len(counts)} rooms)"
        )


@envs.command("list")
def envs_list() -> None:
    """One line per room: id, activities (or ``manipulation``), trajectories, description."""
    with one_transaction() as session:
        paths = dict(
            session.execute(
                select(Trajectory.environment_id, func.count()).group_by(Trajectory.environment_id)
            ).all()
        )
        rooms = session.scalars(select(Environment).order_by(Environment.id)).all()
        if not rooms:
            click.echo("no environments yet: run `planit envs generate` or `planit data import`")
        for env in rooms:
            kind = (
                "manipulation"
                if env.category is EnvironmentCategory.manipulation
                else f"{len(env.spec['activities'])} activities"
            )
            click.echo(f"{env.id:<24} {kind} {paths.get(env.id, 0):>3} paths  {env.description}")


@envs.command("draw")
@click.argument("env_id")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--trajectories/--no-trajectories", default=False, help="Draw its sampled paths.")
def envs_draw(env_id: str, out: Path, trajectories: bool) -> None:
    """Draw room ENV_ID from above to a PNG file."""
    import numpy as np

    with one_transaction() as session:
        env = session.get(Environment, env_id)
        if env is None:
            raise click.BadParameter(f"no environment {env_id!r}", param_hint="ENV_ID")
        try:
            spec = world.environment_spec(env)
        except world.NotNavigation as exc:
            raise click.BadParameter(str(exc), param_hint="ENV_ID") from None
        paths = [np.asarray(t.waypoints) for t in env.trajectories] if trajectories else []
    with writing(out):
        write_png(draw_environment(spec, paths), out)
    click.echo(f"wrote {out}")


@click.group("trajectories")
def trajectories_group() -> None:
    """Sample robot trajectories through the stored rooms."""


@trajectories_group.command("sample")
@click.option("--per-env", default=20, show_default=True, type=click.IntRange(min=1, max=200))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--speed",
    default=0.5,
    show_default=True,
    type=click.FloatRange(min=0.05, max=2.0),
    help="Robot speed, m/s.",
)
def trajectories_sample(per_env: int, seed: int, speed: float) -> None:
    """Sample diverse trajectories for every room that has none yet."""
    with session_factory() as factory:
        with transaction(factory) as session:
            pending = len(world.environments_without_trajectories(session))
        if not pending:
            click.echo("every room already has trajectories")
            return
        with click.progressbar(length=pending, label="sampling trajectories") as bar:
            sampled = data_jobs.sample_trajectories(
                factory, per_env, seed, speed_mps=speed, progress=lambda _d, _t: bar.update(1)
            )
    click.echo(f"stored {sampled.trajectories} trajectories in {sampled.rooms} rooms")
    if sampled.short:
        click.echo(
            f"{len(sampled.short)} room(s) allowed fewer than {per_env} diverse paths: "
            f"{', '.join(sampled.short)}"
        )


#: What ``planit demo`` puts in an empty database.
DEMO_ROOMS = {"bedrooms": 6, "living_rooms": 6, "per_env": 5, "seed": 0}
#: The simulated crowd that labels them on first start: each of the 10 annotators labels
#: every video (600 labels), so that 60 trajectories give a model worth looking at
#: (docs/learning.md measures 3 against 10 labels per video).
DEMO_CROWD = simulation.CrowdSpec(n_annotators=10, labels_per_trajectory=10, noise=0.1, seed=0)


def seed_demo_rooms() -> None:
    """Give an empty database a small set of rooms and trajectories to look at."""
    with one_transaction() as session:
        if session.scalar(select(func.count()).select_from(Environment)):
            return
    click.echo(
        f"first start: generating {DEMO_ROOMS['bedrooms'] + DEMO_ROOMS['living_rooms']} rooms "
        f"with {DEMO_ROOMS['per_env']} trajectories each"
    )
    seed = DEMO_ROOMS["seed"]
    rooms = generate_rooms(DEMO_ROOMS["bedrooms"], DEMO_ROOMS["living_rooms"], seed)
    config = SamplerConfig(n_trajectories=DEMO_ROOMS["per_env"])
    with one_transaction() as session:
        world.add_environments(session, rooms)
        for room in rooms:
            world.add_trajectories(session, sample_room(room.spec, seed, config))
        # The worker renders them in the background; each is usable as soon as it exists.
        queued = videos.enqueue_missing(session)
    click.echo(f"queued {queued} videos for the worker to render")
    # A simulated crowd labels them, so the worker has something to learn from at once.
    with session_factory("planit-demo") as factory:
        crowd = simulation.simulate_crowd(factory, get_settings(), DEMO_CROWD)
    click.echo(
        f"a simulated crowd of {DEMO_CROWD.n_annotators} left {crowd.stored} labels; "
        "the worker learns from them (see /models)"
    )


@click.group()
def data() -> None:
    """Export and import datasets (environments, trajectories, labels as JSON Lines)."""


@data.command("export")
@click.argument("directory", type=click.Path(file_okay=False, path_type=Path))
def data_export(directory: Path) -> None:
    """Write the database's dataset to DIRECTORY."""
    with one_transaction() as session, writing(directory):
        counts = datasets.export_dataset(session, directory)
    click.echo(f"exported {_counts(counts)} to {directory}")


@data.command("import")
@click.argument("directory", type=click.Path(exists=True, file_okay=False, path_type=Path))
def data_import(directory: Path) -> None:
    """Read DIRECTORY and add it to the database: all of it, or nothing."""
    try:
        with one_transaction() as session:
            counts = datasets.import_dataset(session, directory)
    except (DatasetError, world.AlreadyExists) as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"imported {_counts(counts)}")


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{n} {name}" for name, n in counts.items())
