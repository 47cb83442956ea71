"""Alembic migrations of the session database, run by :func:`rehabarm.store.open_store`.

No ``alembic.ini`` is needed: :func:`rehabarm.store.connect.alembic_config` builds the
configuration in code. A developer adding a revision runs, from the repository root::

    python -c "from rehabarm.store.connect import new_revision; new_revision('what changed')"
"""
