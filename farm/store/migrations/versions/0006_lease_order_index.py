"""lease order index (leasing independent of queue depth)

The scheduler reads a job's first queued tasks in task order straight from this index
instead of sorting the farm's whole queue at every lease (farm/manager/scheduler.py).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-21 18:00:00.000000
"""

from __future__ import annotations

from alembic import op

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('tasks', schema=None) as batch_op:
        batch_op.create_index('ix_tasks_lease_order', ['job_id', 'state', 'frame_key', 'index'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('tasks', schema=None) as batch_op:
        batch_op.drop_index('ix_tasks_lease_order')
