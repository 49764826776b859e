"""several labels per query: one per (query, annotator) instead of one per query

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-18 00:00:00.000000
"""

from __future__ import annotations

from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

# 0001 left the one-label-per-query constraint unnamed: SQLite reflects it without a name (batch mode names it by
# this convention), PostgreSQL named it labels_query_id_key.
NAMING = {"uq": "uq_%(table_name)s_%(column_0_name)s"}


def _old_name() -> str:
    return "labels_query_id_key" if op.get_bind().dialect.name == "postgresql" else "uq_labels_query_id"


def upgrade() -> None:
    with op.batch_alter_table("labels", schema=None, naming_convention=NAMING) as batch_op:
        batch_op.drop_constraint(_old_name(), type_="unique")
        batch_op.create_unique_constraint("uq_labels_query_annotator", ["query_id", "annotator_id"])
        batch_op.create_index(batch_op.f("ix_labels_query_id"), ["query_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("labels", schema=None, naming_convention=NAMING) as batch_op:
        batch_op.drop_index(batch_op.f("ix_labels_query_id"))
        batch_op.drop_constraint("uq_labels_query_annotator", type_="unique")
        batch_op.create_unique_constraint(_old_name(), ["query_id"])
