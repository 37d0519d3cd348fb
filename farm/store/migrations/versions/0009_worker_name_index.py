"""worker name index (registration independent of the number of workers)

A registration looks the worker up by name and token (farm/manager/dispatch.py
register): without an index each of 5,000 registrations read the whole workers table.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-22 03:00:00.000000
"""

from __future__ import annotations

from alembic import op

revision = '0009'
down_revision = '0008'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('workers', schema=None) as batch_op:
        batch_op.create_index('ix_workers_name_token', ['name', 'token_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('workers', schema=None) as batch_op:
        batch_op.drop_index('ix_workers_name_token')
