"""``planit plan``: the shortest and the learned-cost path through a room, side by side.

The paper's demonstration: the room and the current model are read from the
database, both paths planned (:func:`planit.planning.preference.plan`), their
lengths and costs printed, and both rendered into one WebM, the shortest on
the left, each half captioned with its length and cost, plus a JPEG poster.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import click

from app.cli_support import check_writable_directory, one_transaction, writing
from app.models import Environment
from app.services import learning, world
from planit.planning.preference import (
    MAX_TIME_LIMIT_S,
    EndpointNotFree,
    NoPathFound,
    PlannerName,
    plan,
)
from planit.planning.robot import DEFAULT_SPEED_MPS


def parse_point(ctx: click.Context, param: click.Parameter, value: str) -> tuple[float, float]:
    """``X,Y`` in metres -> (x, y), or a usage error naming the option."""
    try:
        x, y = (float(part) for part in value.split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not two numbers X,Y (metres)") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise click.BadParameter(f"{value!r} is not two finite numbers X,Y")
    return (x, y)


@click.command("plan")
@click.argument("env_id")
@click.option("--start", required=True, callback=parse_point, help="Start X,Y in metres.")
@click.option("--goal", required=True, callback=parse_point, help="Goal X,Y in metres.")
@click.option(
    "--video",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Side-by-side WebM to write (shortest left, learned right).",
)
@click.option(
    "--poster",
    type=click.Path(dir_okay=False, path_type=Path),
    help="JPEG poster [default: the video's name with .jpg].",
)
@click.option(
    "--planner",
    type=click.Choice(["grid", "rrtstar"]),
    default="grid",
    show_default=True,
    help="Planner of the learned-cost path.",
)
@click.option(
    "--weight",
    type=click.FloatRange(min=0, max=1e6),
    default=1.0,
    show_default=True,
    help="Metres of detour one unit of learned planning cost is worth.",
)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option(
    "--time-limit",
    "time_limit_s",
    type=click.FloatRange(min=0, max=MAX_TIME_LIMIT_S, min_open=True),
    default=2.0,
    show_default=True,
    help="Seconds for rrtstar.",
)
@click.option(
    "--speed",
    type=click.FloatRange(min=0.1, max=3.0),
    default=DEFAULT_SPEED_MPS,
    show_default=True,
    help="Robot speed in the video, m/s.",
)
@click.option(
    "--width",
    type=click.IntRange(64, 1920),
    default=480,
    show_default=True,
    help="Width of one half, pixels.",
)
@click.option("--height", type=click.IntRange(48, 1080), default=360, show_default=True)
@click.option("--fps", type=click.FloatRange(1, 60), default=10.0, show_default=True)
@click.option("--codec", type=click.Choice(["vp8", "vp9"]), default="vp8", show_default=True)
def plan_command(
    env_id: str,
    start: tuple[float, float],
    goal: tuple[float, float],
    video: Path,
    poster: Path | None,
    planner: str,
    weight: float,
    seed: int,
    time_limit_s: float,
    speed: float,
    width: int,
    height: int,
    fps: float,
    codec: str,
) -> None:
    """Plan the shortest and the learned-cost path through ENV_ID and render them side by side."""
    from planit.render.side_by_side import render_side_by_side, timed
    from planit.render.video import VideoSettings

    poster_path = poster or video.with_suffix(".jpg")
    check_outputs(video, poster_path)  # before the planning, which may take half a minute
    with one_transaction() as session:
        env = session.get(Environment, env_id)
        if env is None:
            raise click.BadParameter(f"no environment {env_id!r}", param_hint="ENV_ID")
        try:
            spec = world.environment_spec(env)
        except world.NotNavigation as exc:
            raise click.BadParameter(str(exc), param_hint="ENV_ID") from None
        params = learning.current_params(session)
    if params is None:
        raise click.ClickException(
            "no current model yet: label some videos (or `planit crowd simulate`) "
            "and run `planit learn`"
        )
    try:
        shortest = plan(spec, params, start, goal, planner="shortest", weight=weight)
        learned = plan(
            spec,
            params,
            start,
            goal,
            planner=cast(PlannerName, planner),
            weight=weight,
            seed=seed,
            time_limit_s=time_limit_s,
        )
    except EndpointNotFree as exc:
        raise click.BadParameter(str(exc), param_hint=f"--{exc.which}") from None
    except NoPathFound as exc:
        raise click.ClickException(str(exc)) from None
    captions = (
        f"shortest: {shortest.length_m:.1f} m, cost {shortest.cost:.1f}",
        f"learned: {learned.length_m:.1f} m, cost {learned.cost:.1f}",
    )
    click.echo(
        f"shortest: {shortest.length_m:.2f} m, cost {shortest.cost:.2f} "
        f"(preference {shortest.preference_cost:.2f})"
    )
    click.echo(
        f"learned ({planner}, weight {weight:g}): {learned.length_m:.2f} m, "
        f"cost {learned.cost:.2f} (preference {learned.preference_cost:.2f})"
    )
    with writing(video):
        info = render_side_by_side(
            spec,
            timed(shortest.path, speed),
            timed(learned.path, speed),
            captions,
            video,
            poster_path,
            VideoSettings(width=width, height=height, fps=fps, codec=codec),
        )
    click.echo(
        f"wrote {info.video_path} ({info.width}x{info.height}, {info.n_frames} frames, "
        f"{info.size_bytes / 1e6:.2f} MB) and {info.poster_path}"
    )


def check_outputs(video: Path, poster: Path) -> None:
    """Refuse, in one line, a video that is not ``.webm`` or a file that cannot be written."""
    if video.suffix != ".webm":
        raise click.BadParameter(f"{str(video)!r} does not end in .webm", param_hint="--video")
    for path in (video, poster):
        check_writable_directory(path.parent, shown=path)
