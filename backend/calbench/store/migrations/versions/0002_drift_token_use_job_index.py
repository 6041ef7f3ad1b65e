"""0002: a module's drift threshold, a token's last use, and the index that finds stale jobs.

`module.drift_threshold` (m): past it a daily check says a full calibration is due (None: the
default the full calibration's noise gives). `apitoken.last_used_at`: when the token was last
accepted (written at most once a minute). `ix_job_state_heartbeat`: recovery looks for running
jobs by heartbeat at every start-up and job listing.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("module") as batch_op:
        batch_op.add_column(sa.Column("drift_threshold", sa.Float(), nullable=True))
    with op.batch_alter_table("apitoken") as batch_op:
        batch_op.add_column(sa.Column("last_used_at", sa.DateTime(timezone=True), nullable=True))
    with op.batch_alter_table("job") as batch_op:
        batch_op.create_index("ix_job_state_heartbeat", ["state", "heartbeat_at"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("job") as batch_op:
        batch_op.drop_index("ix_job_state_heartbeat")
    with op.batch_alter_table("apitoken") as batch_op:
        batch_op.drop_column("last_used_at")
    with op.batch_alter_table("module") as batch_op:
        batch_op.drop_column("drift_threshold")
