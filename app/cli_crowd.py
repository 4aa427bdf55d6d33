"""``planit gold``: the expert's reference segments that annotators are scored against."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
from pydantic import TypeAdapter, ValidationError

from app.api.errors import field_path
from app.cli_support import one_transaction
from app.schemas.crowd import SegmentIn
from app.services import gold
from app.services.errors import ServiceError
from app.settings import get_settings
from planit.segments import Segment

SEGMENT_LIST = TypeAdapter(list[SegmentIn])


def read_segments(path: Path) -> list[Segment]:
    """Segments from a JSON file: a list of {start_s, end_s, label}, or {"segments": [...]}."""
    try:
        document: Any = json.loads(path.read_text())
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
    with one_transaction() as session:
        removed = gold.remove_gold(session, trajectory_id)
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
