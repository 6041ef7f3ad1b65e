"""0003: a module's board is a setting in the stored form of workflow/targets.py.

Older rows hold human-readable strings ({"checkerboard": "9x6 80 mm", "dotgrid": "17x13"}),
which named the seed's boards; they become the seed's checkerboard in its stored form, the board
the module's technicians used for the intrinsics. Every other row (one that names a board by
its "kind", an empty one, a sphere module's) is kept. The column's type does not change.
Downgrading keeps the new form (revision 0002's code never read the column).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

SEED_CHECKERBOARD = {"kind": "checkerboard", "cols": 9, "rows": 6, "square": 0.08}

_module = sa.table("module", sa.column("id", sa.String()), sa.column("board", sa.JSON()))


def upgrade() -> None:
    conn = op.get_bind()
    for module_id, board in conn.execute(sa.select(_module.c.id, _module.c.board)).all():
        if isinstance(board, dict) and "checkerboard" in board and "kind" not in board:
            conn.execute(sa.update(_module).where(_module.c.id == module_id)
                         .values(board=SEED_CHECKERBOARD))


def downgrade() -> None:
    pass
