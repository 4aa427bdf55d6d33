"""``planit keys``: create, list and revoke the research API's keys."""

from __future__ import annotations

import click

from app.cli_support import one_transaction
from app.pages.admin_keys import MAX_FORM_RATE_LIMIT
from app.services import api_keys
from app.services.errors import ServiceError
from app.settings import get_settings


@click.group("keys")
def keys_group() -> None:
    """API keys of the research API (docs/api-access.md). Only their hashes are stored."""


@keys_group.command("create")
@click.argument("name")
@click.option(
    "--rate-limit",
    type=click.IntRange(1, MAX_FORM_RATE_LIMIT),  # the admin form's bound; the column is int32
    default=None,
    help="Requests per minute (default: PLANIT_API_KEY_RATE_LIMIT, followed if it changes).",
)
@click.option(
    "--quiet", "-q", is_flag=True, help="Print the key alone (for `KEY=$(planit keys create …)`)."
)
def keys_create(name: str, rate_limit: int | None, quiet: bool) -> None:
    """Create a key called NAME and print it once."""
    try:
        with one_transaction() as session:
            created = api_keys.create(session, name, rate_limit_per_minute=rate_limit)
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    if quiet:
        click.echo(created.plaintext)
        return
    limit = rate_limit or f"the default ({get_settings().api_key_rate_limit})"
    click.echo(f"created API key {created.id} {created.name!r}, {limit} requests per minute:")
    click.echo(created.plaintext)
    click.echo(
        "This is the only time the key is shown: only its hash is stored, so it cannot be "
        "shown again. Copy it now; if it is lost, revoke it and create another.",
        err=True,
    )


@keys_group.command("list")
def keys_list() -> None:
    """One line per key: id, name, prefix, rate limit, created, last used, revoked (no secrets)."""
    default = get_settings().api_key_rate_limit
    with one_transaction() as session:
        keys = api_keys.list_keys(session)
        rows = [
            (
                str(k.id),
                k.name,
                k.prefix + "…",
                f"{k.rate_limit_per_minute}/min" if k.rate_limit_per_minute else f"{default}/min*",
                k.created_at.strftime("%Y-%m-%d %H:%M"),
                k.last_used_at.strftime("%Y-%m-%d %H:%M") if k.last_used_at else "never",
                f"revoked {k.revoked_at:%Y-%m-%d %H:%M}" if k.revoked_at else "active",
            )
            for k in keys
        ]
    if not rows:
        click.echo("no API keys yet: `planit keys create NAME`")
        return
    header = ("id", "name", "prefix", "limit", "created (UTC)", "last used", "status")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    if any(r[3].endswith("*") for r in rows):
        click.echo("* follows PLANIT_API_KEY_RATE_LIMIT")


@keys_group.command("revoke")
@click.argument("name_or_id")
def keys_revoke(name_or_id: str) -> None:
    """Revoke the key with this id or name; it is refused from the next request on."""
    try:
        with one_transaction() as session:
            key = api_keys.revoke(session, name_or_id)
            revoked_at = key.revoked_at
            label = f"{key.id} {key.name!r}"
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"revoked API key {label} at {revoked_at:%Y-%m-%d %H:%M:%S} UTC")
