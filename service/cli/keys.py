"""``wfw keys add/list/revoke``: the API keys of the keys table (``service.jobs.keys``), in the
database of ``WFW_DATA_DIR`` / ``WFW_DATABASE_URL`` (the server's). ``add`` prints the new key once;
``list`` never shows keys; a revoked key gets 401 at its next request.

Exit status: 0 done, 2 bad input (a bad tenant name, an unknown key id).
"""

from __future__ import annotations

import click

from service.cli.common import CliError


def _table():  # type: ignore[no-untyped-def]
    from service.jobs.db import init_db, make_engine
    from service.jobs.keys import KeyTable
    from service.settings import Settings

    engine = make_engine(Settings().resolved_database_url)
    init_db(engine)
    return KeyTable(engine)


@click.group("keys", short_help="Add, list and revoke the server's API keys (the keys table).")
def keys_cmd() -> None:
    """API keys kept (as SHA-256 digests) in the job database, each naming a tenant; they work
    beside WFW_API_KEY and WFW_API_KEYS. A server needs a key on /v1 as soon as it has any."""


@keys_cmd.command("add")
@click.argument("tenant")
@click.option("--label", help="a note shown by list (who or what uses the key)")
def add_cmd(tenant: str, label: str | None) -> None:
    """Make a new key for TENANT and print it (once: only its digest is kept)."""
    try:
        key, info = _table().add(tenant, label)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    click.echo(key)
    click.echo(f"key id {info.key_id} for tenant {info.tenant}: this key is not shown again", err=True)


@keys_cmd.command("list")
@click.option("--all", "everything", is_flag=True, help="revoked keys too")
def list_cmd(everything: bool) -> None:
    """The keys (their ids, tenants, labels and dates; never the keys)."""
    rows = _table().list(include_revoked=everything)
    click.echo("key id        tenant            created (UTC)        revoked (UTC)        label")
    for r in rows:
        revoked = r.revoked_at.strftime("%Y-%m-%d %H:%M:%S") if r.revoked_at else "-"
        click.echo(
            f"{r.key_id:<13} {r.tenant:<17} {r.created_at.strftime('%Y-%m-%d %H:%M:%S'):<20} {revoked:<20} {r.label or ''}"
        )


@keys_cmd.command("revoke")
@click.argument("key_id")
def revoke_cmd(key_id: str) -> None:
    """Revoke the key KEY_ID (from list): requests with it get 401."""
    if not _table().revoke(key_id):
        raise CliError(f"no key {key_id!r} that is not revoked already (see wfw keys list --all)")
    click.echo(f"revoked {key_id}")


COMMANDS = [keys_cmd]
