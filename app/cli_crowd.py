"""``planit gold``, ``planit crowd simulate`` and ``planit learn``: the crowd and the model."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import click
from pydantic import TypeAdapter, ValidationError

from app.api.errors import field_path
from app.cli_support import check_writable_directory, one_transaction, read_text, writing
from app.schemas.crowd import SegmentIn
from app.services import gold, learning, simulation
from app.services.errors import ServiceError
from app.settings import get_settings
from planit.evaluation.scores import Aggregate
from planit.preferences import DEFAULT_PREFERENCE, PREFERENCE_NAMES
from planit.segments import Segment

SEGMENT_LIST = TypeAdapter(list[SegmentIn])


def read_segments(path: Path) -> list[Segment]:
    """Segments from a JSON file: a list of {start_s, end_s, label}, or {"segments": [...]}."""
    try:
        document: Any = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise click.ClickException(f"{path}: not valid JSON ({exc})") from None
    if isinstance(document, dict) and "segments" in document:
        document = document["segments"]
    try:
        parsed = SEGMENT_LIST.validate_python(document)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = field_path(("segments", *first["loc"]))
        raise click.ClickException(f"{path}: {where}: {first['msg']}") from None
    return [Segment(s.start_s, s.end_s, s.label.value) for s in parsed]


@click.group("gold")
def gold_group() -> None:
    """Gold trajectories: known answers mixed into annotators' tasks."""


@gold_group.command("add")
@click.argument("trajectory_id")
@click.option(
    "--segments",
    "segments_file",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help='JSON: [{"start_s": 1.0, "end_s": 2.5, "label": "bad"}, …]',
)
def gold_add(trajectory_id: str, segments_file: Path) -> None:
    """Make TRAJECTORY_ID a gold trajectory with these reference segments (replacing any)."""
    segments = read_segments(segments_file)
    try:
        with one_transaction() as session:
            stored = gold.set_gold(session, trajectory_id, segments, get_settings())
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"{trajectory_id} is gold with {len(stored)} segment(s), snapped to frames:")
    for s in stored:
        click.echo(f"  {s.start_s:7.2f} to {s.end_s:7.2f} s  {s.label}")


@gold_group.command("remove")
@click.argument("trajectory_id")
def gold_remove(trajectory_id: str) -> None:
    """Make TRAJECTORY_ID a regular trajectory again."""
    try:
        with one_transaction() as session:
            removed = gold.remove_gold(session, trajectory_id)
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"removed {removed} gold segment(s) of {trajectory_id}")


@gold_group.command("list")
def gold_list() -> None:
    """Every gold trajectory and how many reference segments it has."""
    with one_transaction() as session:
        rows = gold.gold_summary(session)
    if not rows:
        click.echo(
            "no gold trajectories (add one with `planit gold add TRAJECTORY --segments FILE`)"
        )
    for trajectory_id, n in rows:
        click.echo(f"{trajectory_id}\t{n} segment(s)")


@click.group("crowd")
def crowd_group() -> None:
    """The simulated crowd."""


#: The most simulated annotators (each is built before the first label), as for manipulation.
MAX_ANNOTATORS = 10_000


@crowd_group.command("simulate")
@click.option("--annotators", default=20, show_default=True, type=click.IntRange(1, MAX_ANNOTATORS))
@click.option("--labels-per-trajectory", default=3, show_default=True, type=click.IntRange(min=1))
@click.option(
    "--noise",
    default=0.1,
    show_default=True,
    type=click.FloatRange(0, 1),
    help="Chance that a segment's label is replaced by another (the crowd's average; "
    "each annotator has their own).",
)
@click.option(
    "--spammers",
    default=0.0,
    show_default=True,
    type=click.FloatRange(0, 1),
    help="Share of annotators who answer at random.",
)
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--preference",
    type=click.Choice(PREFERENCE_NAMES),
    default=DEFAULT_PREFERENCE,
    show_default=True,
    help="The annotators' true preference: the PlanIt model with its reference parameters, "
    "or hand-written proxemics outside the model (docs/simulated-crowds.md).",
)
def crowd_simulate(
    annotators: int,
    labels_per_trajectory: int,
    noise: float,
    spammers: float,
    seed: int,
    preference: str,
) -> None:
    """Label every trajectory with simulated annotators who judge by a true preference
    (stored as simulated labels, through the labels service)."""
    from app.cli_support import session_factory

    if labels_per_trajectory > annotators:
        click.echo(
            f"warning: --labels-per-trajectory {labels_per_trajectory} is more than "
            f"--annotators {annotators}: each annotator labels a trajectory once, so it "
            f"stores at most {annotators} per trajectory",
            err=True,
        )
    spec = simulation.CrowdSpec(
        annotators, labels_per_trajectory, noise, spammers, seed, preference=preference
    )
    with session_factory() as factory:
        try:
            outcome = simulation.simulate_crowd(
                factory,
                get_settings(),
                spec,
                progress=lambda done, total: click.echo(f"  {done}/{total} trajectories"),
            )
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
    shares = ", ".join(f"{k} {v}" for k, v in sorted(outcome.labels.items()))
    click.echo(
        f"stored {outcome.stored} simulated labels ({preference} preference) on "
        f"{outcome.trajectories} trajectories ({outcome.replayed} already there); "
        f"segments: {shares}"
    )


@crowd_group.command("campaign")
@click.option(
    "--policy",
    type=click.Choice(["balanced", "active"]),
    default="active",
    show_default=True,
    help="How tasks are handed out (PLANIT_CROWD_ASSIGNMENT).",
)
@click.option(
    "--annotators", default=200, show_default=True, type=click.IntRange(1, MAX_ANNOTATORS)
)
@click.option(
    "--labels",
    default=None,
    type=click.IntRange(min=1),
    help="Labels to collect [default: until every trajectory has K labels].",
)
@click.option(
    "--preference",
    type=click.Choice(PREFERENCE_NAMES),
    default=DEFAULT_PREFERENCE,
    show_default=True,
    help="The simulated annotators' true preference (docs/simulated-crowds.md).",
)
@click.option("--noise", default=0.1, show_default=True, type=click.FloatRange(0, 1))
@click.option("--spammers", default=0.1, show_default=True, type=click.FloatRange(0, 1))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--holdout",
    default=0.3,
    show_default=True,
    type=click.FloatRange(0, 1, min_open=True, max_open=True),
    help="Share of each category's rooms held out to score the model (never handed out).",
)
@click.option(
    "--learn-every",
    default=100,
    show_default=True,
    type=click.IntRange(min=1),
    help="A learn job at least every this many labels (sooner while labels are few, and "
    "at 20, 50, 100, 200, ... labels).",
)
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the learning curve as JSON.",
)
def crowd_campaign(
    policy: str,
    annotators: int,
    labels: int | None,
    preference: str,
    noise: float,
    spammers: float,
    seed: int,
    holdout: float,
    learn_every: int,
    out_file: Path | None,
) -> None:
    """Play a whole simulated campaign through the real hand-out, labels service and learn
    job, in a scratch database built from this one's rooms (which is only read); print the
    held-out misclassification of the current model as labels arrive."""
    from app.cli_support import session_factory
    from app.services import campaign

    if out_file is not None:
        check_writable_directory(out_file.parent, shown=out_file)  # before the campaign
    with session_factory() as factory:
        rooms = campaign.load_world(factory)
    spec = campaign.CampaignSpec(
        policy="active" if policy == "active" else "balanced",
        labels=labels,
        annotators=annotators,
        preference=preference,
        noise=noise,
        spammers=spammers,
        seed=seed,
        holdout=holdout,
        learn_every=learn_every,
    )
    try:
        result = campaign.run_campaign(rooms, get_settings(), spec, progress=click.echo)
    except ValueError as exc:  # too few rooms
        raise click.ClickException(str(exc)) from None
    click.echo(
        f"{result.stored} labels on {result.labelled_trajectories} of {result.trajectories} "
        f"trajectories ({result.train_rooms} rooms; {result.test_rooms} held out), "
        f"{result.learns} learns ({result.learn_seconds:.0f} s), {result.seconds:.0f} s in all"
    )
    if out_file is not None:
        with writing(out_file):
            out_file.write_text(json.dumps(campaign.as_json(result), indent=2) + "\n")
        click.echo(f"wrote {out_file}")


@click.command("learn")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
def learn_command(seed: int) -> None:
    """Fit the model from every label now, publish its heatmaps and make it current."""
    from app.cli_support import session_factory

    with session_factory() as factory:
        try:
            summary = learning.learn(factory, get_settings(), seed=seed)
        except learning.NothingToLearn as exc:
            raise click.ClickException(str(exc)) from None
    click.echo(
        f"model version {summary['model_version']} is current: {summary['n_waypoints']} "
        f"waypoints from {summary['n_labels']} labels, {summary['n_iter']} iterations "
        f"({'converged' if summary['converged'] else 'not converged'}), "
        f"{summary['heatmaps']} heatmaps"
    )


@click.command("evaluate")
@click.option(
    "--report",
    "report_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Directory for report.md and its figures.",
)
@click.option(
    "--dataset",
    "dataset_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    help="Evaluate an exported dataset (planit data export) instead of the database.",
)
@click.option("--folds", default=5, show_default=True, type=click.IntRange(min=2))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0))
@click.option(
    "--aggregate",
    type=click.Choice(["median", "min"]),
    default="median",
    show_default=True,
    help="How annotators' scores of a trajectory become its ground truth.",
)
@click.option(
    "--options/--no-options",
    "compare_options",
    default=True,
    show_default=True,
    help="Also compare the background component and reliability weights (simulated crowds).",
)
@click.option(
    "--crowd",
    "crowd_names",
    multiple=True,
    default=("labels",),
    show_default=True,
    help="Report Table I for this crowd (repeatable): 'labels' for the labels as loaded, "
    "a preference (e.g. 'planit') for the same rooms relabelled in memory by a simulated "
    "crowd with that preference and 10% spammers.",
)
@click.option(
    "--manipulation/--no-manipulation",
    default=False,
    show_default=True,
    help="Also evaluate the manipulation model on simulated scenes (manipulation.md, "
    "linked from report.md; about eight minutes with the exposure refit, two to three "
    "without).",
)
@click.option(
    "--campaign/--no-campaign",
    default=False,
    show_default=True,
    help="Also play whole simulated campaigns (balanced, and active under each "
    "informativeness score) on the planit and proxemic crowds, two seeds each "
    "(campaign.md, its charts in report.md; minutes per campaign, docs/active.md).",
)
@click.option(
    "--campaign-labels",
    default=None,
    type=click.IntRange(min=1),
    help="Labels per campaign [default: until every trajectory has K labels].",
)
def evaluate_command(
    report_dir: Path,
    dataset_dir: Path | None,
    folds: int,
    seed: int,
    aggregate: Aggregate,
    compare_options: bool,
    crowd_names: tuple[str, ...],
    manipulation: bool,
    campaign: bool,
    campaign_labels: int | None,
) -> None:
    """The paper's protocols on the labels (of the database, or of --dataset): baselines,
    ours within and across categories, nDCG, a learning curve; written as a report."""
    from app.services import evaluation
    from planit.dataset import DatasetError, read_dataset
    from planit.evaluation.protocol import TooFewRooms, rooms_from_dataset

    check_writable_directory(report_dir)  # before minutes of evaluation, not after them
    if dataset_dir is not None:
        try:
            rooms = rooms_from_dataset(read_dataset(dataset_dir))
        except DatasetError as exc:
            raise click.ClickException(str(exc)) from None
    else:
        with one_transaction() as session:
            rooms = evaluation.load_rooms(session)
    if not rooms:
        raise click.ClickException(
            "no labelled trajectories: label some (or `planit crowd simulate`)"
        )
    protocol = evaluation.protocol_settings(
        get_settings(), folds=folds, seed=seed, aggregate=aggregate
    )
    try:
        steps = evaluation.progress_steps(
            rooms, protocol, crowds=len(set(crowd_names)), compare_options=compare_options
        )
        crowds = evaluation.crowds_of(rooms, crowd_names, seed)
    except (TooFewRooms, ValueError) as exc:  # too few rooms per fold; an unknown crowd
        raise click.ClickException(str(exc)) from None
    if manipulation:
        from planit.manipulation.evaluation import StudySettings, write_manipulation_report

        click.echo("evaluating the manipulation model (simulated scenes and crowds) ...")
        manipulation_study = StudySettings(exposure=get_settings().learn_exposure)
        with writing(report_dir):
            written = write_manipulation_report(report_dir, manipulation_study)
        click.echo(f"wrote {written}")
    if campaign:
        import time

        from app.services import campaign_report

        began = time.perf_counter()
        try:
            study = campaign_report.run_study(
                rooms,
                get_settings(),
                labels=campaign_labels,
                processes=os.cpu_count() or 1,
                progress=click.echo,
            )
        except ValueError as exc:  # a category with one room
            raise click.ClickException(str(exc)) from None
        with writing(report_dir):
            written = campaign_report.write_campaign_report(
                study, report_dir, seconds=time.perf_counter() - began
            )
        click.echo(f"wrote {written}")
    with (
        writing(report_dir),
        click.progressbar(length=steps, label="evaluating", show_pos=True) as bar,
    ):
        path = evaluation.write_report(
            rooms,
            report_dir,
            protocol,
            crowds=crowds,
            compare_options=compare_options,
            progress=lambda _s: bar.update(1),
        )
    click.echo(f"wrote {path}")
