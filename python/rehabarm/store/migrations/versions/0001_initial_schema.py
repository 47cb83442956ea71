"""The initial schema: subjects, setups, sessions, rounds, round_sides, events, sample_chunks.

Revision ID: 0001
Revises: (none)
Create Date: 2026-12-15
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

import rehabarm.store.schema

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "setups",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("config_hash", sa.String(length=64), nullable=False),
        sa.Column("config", rehabarm.store.schema.Document(), nullable=False),
        sa.Column("created_utc", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("config_hash"),
    )
    op.create_table(
        "subjects",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("pseudonym", sa.String(length=64), nullable=False),
        sa.Column("config", rehabarm.store.schema.Document(), nullable=False),
        sa.Column("created_utc", sa.DateTime(), nullable=False),
        sa.Column("updated_utc", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("pseudonym"),
    )
    op.create_table(
        "sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("setup_id", sa.Integer(), nullable=False),
        sa.Column("protocol_name", sa.String(length=200), nullable=False),
        sa.Column("protocol_text", sa.Text(), nullable=False),
        sa.Column("config", rehabarm.store.schema.Document(), nullable=False),
        sa.Column("config_hash", sa.String(length=64), nullable=False),
        sa.Column("software_version", sa.String(length=64), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=True),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("started_utc", sa.DateTime(), nullable=False),
        sa.Column("finished_utc", sa.DateTime(), nullable=True),
        sa.Column("pid", sa.Integer(), nullable=False),
        sa.Column("hostname", sa.String(length=255), nullable=False),
        sa.Column("process_start", sa.BigInteger(), nullable=True),
        sa.CheckConstraint(
            "status IN ('running', 'finished', 'aborted')", name="ck_sessions_status"
        ),
        sa.ForeignKeyConstraint(
            ["setup_id"],
            ["setups.id"],
        ),
        sa.ForeignKeyConstraint(
            ["subject_id"],
            ["subjects.id"],
        ),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_sessions_subject_id"), ["subject_id"], unique=False)

    op.create_table(
        "events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("time_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("round", sa.Integer(), nullable=True),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("cause", sa.String(length=200), nullable=False),
        sa.Column("event_values", rehabarm.store.schema.Document(), nullable=False),
        sa.Column("recorded_utc", sa.DateTime(), nullable=False),
        sa.CheckConstraint("kind IN ('fault', 'operator', 'session')", name="ck_events_kind"),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["sessions.id"],
        ),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_events_session_id"), ["session_id"], unique=False)

    op.create_table(
        "rounds",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("round_index", sa.Integer(), nullable=False),
        sa.Column("phase", sa.String(length=200), nullable=False),
        sa.Column("task", sa.String(length=32), nullable=False),
        sa.Column("level", sa.Integer(), nullable=True),
        sa.Column("started_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("duration_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("pretrain", sa.Boolean(), nullable=False),
        sa.CheckConstraint("status IN ('done', 'faulted')", name="ck_rounds_status"),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["sessions.id"],
        ),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("session_id", "round_index", name="uq_rounds_session_round"),
    )
    op.create_table(
        "sample_chunks",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("round", sa.Integer(), nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("first_t_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("rows", sa.Integer(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["sessions.id"],
        ),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("session_id", "seq", name="uq_sample_chunks_session_seq"),
    )
    with op.batch_alter_table("sample_chunks", schema=None) as batch_op:
        batch_op.create_index(
            "ix_sample_chunks_session_round", ["session_id", "round", "seq"], unique=False
        )

    op.create_table(
        "round_sides",
        sa.Column("round_id", sa.Integer(), nullable=False),
        sa.Column("side", sa.String(length=8), nullable=False),
        sa.Column("k", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("eta_per_m2", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("desired_peak_speed_m_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("desired_smoothness", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("desired_duration_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("measured_peak_speed_m_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("measured_smoothness", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("measured_duration_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("mean_force_human_n", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("mean_force_rep_n", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("max_force_rep_n", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("deviation_m", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("left_workspace_s", rehabarm.store.schema.Real(), nullable=True),
        sa.Column("desired", rehabarm.store.schema.Document(), nullable=True),
        sa.Column("measured", rehabarm.store.schema.Document(), nullable=True),
        sa.Column("decision", rehabarm.store.schema.Document(), nullable=True),
        sa.CheckConstraint("side IN ('left', 'right')", name="ck_round_sides_side"),
        sa.ForeignKeyConstraint(
            ["round_id"],
            ["rounds.id"],
        ),
        sa.PrimaryKeyConstraint("round_id", "side"),
    )


def downgrade() -> None:
    op.drop_table("round_sides")
    with op.batch_alter_table("sample_chunks", schema=None) as batch_op:
        batch_op.drop_index("ix_sample_chunks_session_round")

    op.drop_table("sample_chunks")
    op.drop_table("rounds")
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_events_session_id"))

    op.drop_table("events")
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_sessions_subject_id"))

    op.drop_table("sessions")
    op.drop_table("subjects")
    op.drop_table("setups")
