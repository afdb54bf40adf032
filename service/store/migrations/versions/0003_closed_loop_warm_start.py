"""Closed-loop jobs and warm starts: jobs.closed_loop (the validated loop, JSON) and jobs.warm_start
(the id of the job whose solution starts this one).

Before this revision a closed-loop job kept its loop under the key ``closed_loop`` of its options;
the upgrade moves it to the new column, the downgrade puts it back.

Revision ID: 0003
Revises: 0002
"""

import json

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

_jobs = sa.table("jobs", sa.column("seq", sa.Integer), sa.column("options", sa.Text),
                 sa.column("closed_loop", sa.Text))


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("closed_loop", sa.Text))
        batch.add_column(sa.Column("warm_start", sa.String(32)))
    conn = op.get_bind()
    rows = conn.execute(sa.select(_jobs.c.seq, _jobs.c.options)
                        .where(_jobs.c.options.like('%"closed_loop"%'))).all()
    for seq, text in rows:
        options = json.loads(text)
        if not isinstance(options, dict) or options.get("closed_loop") is None:
            continue
        loop = options.pop("closed_loop")
        conn.execute(sa.update(_jobs).where(_jobs.c.seq == seq).values(
            options=json.dumps(options, separators=(",", ":")),
            closed_loop=json.dumps(loop, separators=(",", ":"))))


def downgrade() -> None:
    conn = op.get_bind()
    rows = conn.execute(sa.select(_jobs.c.seq, _jobs.c.options, _jobs.c.closed_loop)
                        .where(_jobs.c.closed_loop.is_not(None))).all()
    for seq, text, loop in rows:
        options = {**json.loads(text), "closed_loop": json.loads(loop)}
        conn.execute(sa.update(_jobs).where(_jobs.c.seq == seq).values(
            options=json.dumps(options, separators=(",", ":"))))
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("warm_start")
        batch.drop_column("closed_loop")
