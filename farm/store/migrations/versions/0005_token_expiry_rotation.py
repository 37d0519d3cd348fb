"""token expiry and rotation

A token may carry an expiry (`expires_at`, UNIX seconds; NULL: never) and remembers when
its secret was last rotated (`rotated_at`). Existing tokens never expire, as before.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-21 17:30:00.000000
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0005'
down_revision = '0004'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('tokens', schema=None) as batch_op:
        batch_op.add_column(sa.Column('expires_at', sa.Float(), nullable=True))
        batch_op.add_column(sa.Column('rotated_at', sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('tokens', schema=None) as batch_op:
        batch_op.drop_column('rotated_at')
        batch_op.drop_column('expires_at')
