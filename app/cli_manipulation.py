"""``planit manipulation``: manipulation scenes and held-object paths (docs/manipulation.md)."""

from __future__ import annotations

import click
import numpy as np

from app.cli_support import cli_settings, session_factory
from app.db import transaction
from app.services import manipulation, world
from app.services.manipulation_sim import ManipulationCrowdSpec, simulate_manipulation_crowd
from planit.manipulation.generator import generate_scene
from planit.manipulation.simulator import PREFERENCES
from planit.manipulation.spec import HeldPath, ManipulationScene
from planit.manipulation.trajectories import sample_paths

#: Short names on the command line for :data:`planit.manipulation.generator.HELD_KINDS`.
HELD_NAMES = {"knife": "knife", "glass": "glass_of_water", "mug": "hot_mug"}


@click.group("manipulation")
def manipulation_group() -> None:
    """Manipulation scenes: the robot carrying a knife, a glass or a mug near people."""


@manipulation_group.command("generate")
@click.option("--scenes", default=1, show_default=True, type=click.IntRange(min=1, max=500))
@click.option("--paths", default=5, show_default=True, type=click.IntRange(min=1, max=50))
@click.option(
    "--held",
    "held",
    multiple=True,
    type=click.Choice(sorted(HELD_NAMES)),
    help="What the robot carries (repeat for several, taken in turn; default: all three).",
)
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--grid-step",
    "grid_step_m",
    default=0.1,
    show_default=True,
    type=click.FloatRange(min=0.03, max=0.3),
    help="Spacing (m) of the inverse-kinematics reachability grid the paths are kept inside.",
)
def manipulation_generate(
    scenes: int, paths: int, held: tuple[str, ...], seed: int, grid_step_m: float
) -> None:
    """Generate scenes and reachable held-object paths (PR2 inverse kinematics); store them.

    Scene ids are ``manip-sSEED-NNN``, path ids ``manip-sSEED-NNN-tMM``; render
    their videos with ``planit render --all``.
    """
    kinds = [HELD_NAMES[h] for h in (held or sorted(HELD_NAMES))]
    generated: list[tuple[ManipulationScene, list[HeldPath]]] = []
    with (
        session_factory() as factory,  # refuses an unmigrated database before the work
        click.progressbar(length=scenes, label="generating scenes") as bar,
    ):
        for i in range(scenes):
            rng = np.random.default_rng([seed, i])
            scene = generate_scene(rng, kinds[i % len(kinds)], scene_id=f"manip-s{seed}-{i:03d}")
            # pybullet is imported here: it prints a banner every other command would show.
            from planit.manipulation.reach import reachability_for

            reach = reachability_for(scene, grid_step_m=grid_step_m)
            generated.append((scene, sample_paths(rng, scene, paths, reach)))
            bar.update(1)
        try:
            with transaction(factory) as session:
                for scene, held_paths in generated:
                    manipulation.add_scene(session, scene, seed=seed)
                    manipulation.add_paths(session, scene.id, held_paths, seed=seed)
        except world.AlreadyExists as exc:
            raise click.ClickException(str(exc)) from None
    total = sum(len(p) for _, p in generated)
    click.echo(f"stored {len(generated)} manipulation scenes with {total} paths")
    for kind in sorted({s.held.kind for s, _ in generated}):
        n = sum(s.held.kind == kind for s, _ in generated)
        click.echo(f"{kind.replace('_', ' ')}: {n} scenes")


@manipulation_group.command("simulate")
@click.option("--annotators", default=30, show_default=True, type=click.IntRange(1, 10_000))
@click.option("--labels-per-path", default=3, show_default=True, type=click.IntRange(1, 100))
@click.option("--noise", default=0.1, show_default=True, type=click.FloatRange(0.0, 0.5))
@click.option("--spammers", default=0.0, show_default=True, type=click.FloatRange(0.0, 1.0))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--preference",
    default="pairs",
    show_default=True,
    type=click.Choice(sorted(PREFERENCES)),
    help="The crowd's true preference: the attribute-pair model or a clearance rule.",
)
def manipulation_simulate(
    annotators: int,
    labels_per_path: int,
    noise: float,
    spammers: float,
    seed: int,
    preference: str,
) -> None:
    """Label every manipulation path with simulated annotators, through the labels service."""
    crowd = ManipulationCrowdSpec(
        n_annotators=annotators,
        labels_per_path=labels_per_path,
        noise=noise,
        spammers=spammers,
        seed=seed,
        preference=preference,
    )
    with session_factory() as factory:
        try:
            outcome = simulate_manipulation_crowd(factory, cli_settings(), crowd)
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
    segments = ", ".join(f"{k} {v}" for k, v in sorted(outcome.labels.items()))
    click.echo(
        f"stored {outcome.stored} labels on {outcome.trajectories} manipulation paths "
        f"({outcome.replayed} already stored); segments: {segments or 'none'}"
    )
