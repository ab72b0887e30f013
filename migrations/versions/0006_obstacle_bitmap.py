"""Sites keep their obstacles as a compressed bitmap with their count, not as a JSON list of cells.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-20 10:00:00
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence

import numpy as np
import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = '0006'
down_revision: str | None = '0005'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(astext_type=sa.Text()), 'postgresql')


def _cells(value: object) -> list:
    return json.loads(value) if isinstance(value, (str, bytes)) else list(value or [])


def upgrade() -> None:
    with op.batch_alter_table('sites', schema=None) as batch_op:
        batch_op.add_column(sa.Column('obstacle_count', sa.Integer(), nullable=False, server_default='0'))
        batch_op.add_column(sa.Column('obstacle_bitmap', sa.LargeBinary(), nullable=False, server_default=sa.text("''")))
    conn = op.get_bind()
    sites = sa.table('sites', sa.column('id', sa.Integer), sa.column('width', sa.Integer), sa.column('height', sa.Integer),
                     sa.column('obstacles', JSON_TYPE), sa.column('obstacle_count', sa.Integer),
                     sa.column('obstacle_bitmap', sa.LargeBinary))
    for row in conn.execute(sa.select(sites.c.id, sites.c.width, sites.c.height, sites.c.obstacles)).all():
        grid = np.zeros((row.height, row.width), dtype=bool)
        xy = np.asarray(_cells(row.obstacles), dtype=np.int64).reshape(-1, 2)
        grid[xy[:, 1], xy[:, 0]] = True
        conn.execute(sites.update().where(sites.c.id == row.id).values(
            obstacle_count=int(grid.sum()), obstacle_bitmap=zlib.compress(np.packbits(grid.reshape(-1)).tobytes(), 6)))
    with op.batch_alter_table('sites', schema=None) as batch_op:
        batch_op.alter_column('obstacle_count', server_default=None)
        batch_op.alter_column('obstacle_bitmap', server_default=None)
        batch_op.drop_column('obstacles')


def downgrade() -> None:
    with op.batch_alter_table('sites', schema=None) as batch_op:
        batch_op.add_column(sa.Column('obstacles', JSON_TYPE, nullable=True))
    conn = op.get_bind()
    sites = sa.table('sites', sa.column('id', sa.Integer), sa.column('width', sa.Integer), sa.column('height', sa.Integer),
                     sa.column('obstacles', JSON_TYPE), sa.column('obstacle_bitmap', sa.LargeBinary))
    for row in conn.execute(sa.select(sites.c.id, sites.c.width, sites.c.height, sites.c.obstacle_bitmap)).all():
        cells: list = []
        if row.obstacle_bitmap:
            bits = np.unpackbits(np.frombuffer(zlib.decompress(row.obstacle_bitmap), dtype=np.uint8))
            ys, xs = np.nonzero(bits[: row.width * row.height].reshape(row.height, row.width))
            cells = np.column_stack((xs, ys)).tolist()
        conn.execute(sites.update().where(sites.c.id == row.id).values(obstacles=cells))
    with op.batch_alter_table('sites', schema=None) as batch_op:
        batch_op.alter_column('obstacles', nullable=False)
        batch_op.drop_column('obstacle_count')
        batch_op.drop_column('obstacle_bitmap')
