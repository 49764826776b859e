"""leases and check queries: a query leased to several annotators at once (a row per lease instead of the query's
lease columns), and the known answer of a check query

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-19 09:00:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

queries = sa.table(
    "queries",
    sa.column("id"),
    sa.column("status"),
    sa.column("leased_to"),
    sa.column("leased_at"),
    sa.column("lease_expires_at"),
)
leases = sa.table(
    "leases", sa.column("query_id"), sa.column("annotator_id"), sa.column("leased_at"), sa.column("expires_at")
)


def upgrade() -> None:
    op.create_table(
        "leases",
        sa.Column("query_id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("leased_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["annotator_id"], ["annotators.id"]),
        sa.ForeignKeyConstraint(["query_id"], ["queries.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("query_id", "annotator_id"),
    )
    with op.batch_alter_table("leases", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_leases_annotator_id"), ["annotator_id"], unique=False)

    # Each held query's one lease becomes its row; the query goes back to "pending" (not labelled yet), the status
    # a query keeps until it has its labels: whether someone holds it is the leases' to say.
    op.execute(
        leases.insert().from_select(
            ["query_id", "annotator_id", "leased_at", "expires_at"],
            sa.select(
                queries.c.id,
                queries.c.leased_to,
                sa.func.coalesce(queries.c.leased_at, queries.c.lease_expires_at),
                queries.c.lease_expires_at,
            ).where(
                queries.c.status == "leased", queries.c.leased_to.is_not(None), queries.c.lease_expires_at.is_not(None)
            ),
        )
    )
    op.execute(queries.update().where(queries.c.status == "leased").values(status="pending"))

    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.drop_column("leased_to")
        batch_op.drop_column("lease_expires_at")
        batch_op.drop_column("leased_at")
        batch_op.add_column(sa.Column("known_y", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.drop_column("known_y")
        batch_op.add_column(sa.Column("leased_to", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("lease_expires_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("leased_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.create_foreign_key("fk_queries_leased_to_annotators", "annotators", ["leased_to"], ["id"])

    # One lease per query fits the old columns: of several, the one that expires last.
    bind = op.get_bind()
    for lease in bind.execute(sa.select(leases).order_by(leases.c.expires_at)).all():
        bind.execute(
            queries.update()
            .where(queries.c.id == lease.query_id)
            .values(
                status="leased",
                leased_to=lease.annotator_id,
                leased_at=lease.leased_at,
                lease_expires_at=lease.expires_at,
            )
        )

    with op.batch_alter_table("leases", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_leases_annotator_id"))

    op.drop_table("leases")
