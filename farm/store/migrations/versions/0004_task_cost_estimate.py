"""task cost estimate (tiles leased costliest first)

A worker's cost probe of a frame gives each of its tile tasks a relative cost; the
scheduler leases a frame's tiles in descending cost. Existing rows have none (NULL),
which keeps their index order.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14 08:40:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('tasks', schema=None) as batch_op:
        batch_op.add_column(sa.Column('cost_estimate', sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('tasks', schema=None) as batch_op:
        batch_op.drop_column('cost_estimate')
