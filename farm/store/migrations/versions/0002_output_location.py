"""output location (job folder or shared storage)

Outputs written by workers straight to a job's `output_dir` on shared storage are
recorded by absolute path with location "shared"; existing rows are in the job folder.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 04:26:53.970248
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('outputs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('location', sa.String(length=8), server_default='job', nullable=False))



def downgrade() -> None:
    with op.batch_alter_table('outputs', schema=None) as batch_op:
        batch_op.drop_column('location')

