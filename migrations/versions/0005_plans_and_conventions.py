"""Saved calibration plans and the instrument convention they were made under.

* ``instrument_conventions``: versioned rows of the roll convention — the sign of the roll in the
  instrument-frame angle (θ' = θ − PA_APER, ``minus``, or θ + PA_APER, ``plus``; ``robust`` when plans must
  hold under both), the offset between the observatory's nominal roll and the polarimetric 0° axis, and
  their sources.  Version ``polstd-1`` is inserted: ``robust``, offset 0°, with the sources of the open
  question (roman_pointing's +Z axis agrees with polstd's nominal roll to 0.01°; corgidrp 5.1.1 uses both
  signs).  The newest row is the current convention.
* ``plans``: a ``polstd plan`` result under a name, with its set, band, objective, convention version,
  code version, the member rolls and the whole plan object (members' dates, rolls, the set's values with
  their provenance, the confirmed budget).

Downgrading drops both tables.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-13
"""

import datetime as dt
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# A frozen copy of this revision's default convention (never import live polstd code).
DEFAULT_CONVENTION = {
    "version": "polstd-1",
    "sign": "robust",
    "axis_offset_deg": 0.0,
    "description": "roll sign unsettled: plans are optimized for the worse of θ' = θ − PA_APER and "
    "θ' = θ + PA_APER; PA_APER is the Sun's position angle at the star plus the axis offset, ∓ 15°",
    "sources": {
        "nominal_roll": "roman-corgi/roman_pointing (commit d5d43ff): observatory +Z position angle at zero "
        "roll; polstd's nominal roll agrees to 0.01° every day (tests/unit/test_roman_pointing_reference.py)",
        "minus": "corgidrp 5.1.1 science step and corgisim: θ − PA_APER",
        "plus": "corgidrp 5.1.1 generate_mueller_matrix_cal and its mocks: θ + PA_APER",
        "axis_offset": "no value supplied by the project: 0° (EXCAM +Y is at +Z + 150° in roman_pointing)",
    },
}


def upgrade() -> None:
    conventions = op.create_table(
        "instrument_conventions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("version", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("sign", sa.String(length=16), nullable=False),
        sa.Column("axis_offset_deg", sa.Float(), nullable=False),
        sa.Column("description", sa.Text(), nullable=False),
        sa.Column("sources", sa.JSON(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_instrument_conventions")),
        sa.UniqueConstraint("version", name=op.f("uq_instrument_conventions_version")),
    )
    op.create_table(
        "plans",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=128), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("set_name", sa.String(length=128), nullable=False),
        sa.Column("band", sa.String(length=16), nullable=False),
        sa.Column("objective", sa.String(length=32), nullable=False),
        sa.Column("convention_version", sa.String(length=64), nullable=False),
        sa.Column("code_version", sa.String(length=64), nullable=False),
        sa.Column("member_rolls", sa.JSON(), nullable=False),
        sa.Column("plan", sa.JSON(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_plans")),
        sa.UniqueConstraint("name", name=op.f("uq_plans_name")),
    )
    with op.batch_alter_table("plans", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_plans_set_name"), ["set_name"], unique=False)
    created = dt.datetime(2026, 12, 13, tzinfo=dt.UTC)
    if op.get_bind().dialect.name == "sqlite":  # stored as UTC without an offset (as polstd's UTCDateTime)
        created = created.replace(tzinfo=None)
    op.bulk_insert(conventions, [{**DEFAULT_CONVENTION, "created_at": created}])


def downgrade() -> None:
    with op.batch_alter_table("plans", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_plans_set_name"))
    op.drop_table("plans")
    op.drop_table("instrument_conventions")
