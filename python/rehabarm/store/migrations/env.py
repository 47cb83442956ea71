"""Alembic's environment: migrate on the connection that open_store hands over."""

from __future__ import annotations

from alembic import context

from rehabarm.store.schema import metadata

connection = context.config.attributes.get("connection")
if connection is None:  # e.g. `alembic upgrade --sql`: not supported
    raise RuntimeError(
        "rehabarm's migrations run on a live connection: use rehabarm.store.open_store(url)"
    )
context.configure(
    connection=connection,
    target_metadata=metadata,
    transactional_ddl=True,  # SQLite can roll back DDL too: a failed migration leaves nothing
    render_as_batch=True,  # ALTER TABLE on SQLite goes through a copy of the table
    compare_type=True,
)
with context.begin_transaction():
    context.run_migrations()
