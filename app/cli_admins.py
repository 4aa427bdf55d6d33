"""``planit admins``: create, list and remove the admin dashboard's named admins."""

from __future__ import annotations

import sys

import click

from app.cli_support import one_transaction
from app.services import admins
from app.services.errors import ServiceError


@click.group("admins")
def admins_group() -> None:
    """Named admins of /admin (docs/admin.md). Only Argon2 hashes of passwords are stored.

    The admin called "admin" is PLANIT_ADMIN_PASSWORD's and is not listed here.
    """


@admins_group.command("create")
@click.argument("name")
@click.option(
    "--password-stdin",
    is_flag=True,
    help="Read the password from the first line of standard input (for scripts).",
)
def admins_create(name: str, password_stdin: bool) -> None:
    """Add an admin called NAME; the password is asked for twice (hidden)."""
    if password_stdin:
        password = _stdin_password()
    else:
        password = click.prompt("Password", hide_input=True, confirmation_prompt=True)
    try:
        with one_transaction() as session:
            admin = admins.create(session, name, password)
            label = f"{admin.id} {admin.name!r}"
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"created admin {label}; they log in at /admin/login")


def _stdin_password() -> str:
    # Bytes, decoded here: a text stdin in the C locale would smuggle undecodable bytes
    # in as surrogates, which no password hash can encode.
    line = sys.stdin.buffer.readline()
    try:
        return line.decode("utf-8").rstrip("\r\n")
    except UnicodeDecodeError:
        raise click.ClickException("the password on standard input is not UTF-8 text") from None


@admins_group.command("list")
def admins_list() -> None:
    """One line per named admin: id, name, created (no hashes)."""
    with one_transaction() as session:
        rows = [
            (str(a.id), a.name, a.created_at.strftime("%Y-%m-%d %H:%M"))
            for a in admins.list_admins(session)
        ]
    if not rows:
        click.echo("no named admins yet: `planit admins create NAME`")
        return
    header = ("id", "name", "created (UTC)")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())


@admins_group.command("remove")
@click.argument("name")
def admins_remove(name: str) -> None:
    """Remove the admin called NAME; their sessions are refused from their next request."""
    try:
        with one_transaction() as session:
            admins.remove(session, name)
    except ServiceError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"removed admin {name.strip()!r}")
