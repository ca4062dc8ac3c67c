"""Built-in data: the six adopted standards of Mizuki et al. (2026) and the fpm, nd and zellem22 sets.

The values are frozen here (a migration is history): the stars with their
published Band 1 and Band 4 predictions (kept as the literature source
"Mizuki et al. 2026"), and the built-in calibrator sets.  Downgrading removes
the sets and the published predictions, and the built-in stars unless other
data now refer to them.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12
"""

import re
from collections.abc import Sequence
from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import op


def normalize_identifier(name: str) -> str:
    """The identifier normalization of this revision (case-folded, whitespace collapsed): a frozen copy, so
    that this revision never changes with polstd's code."""
    return re.sub(r"\s+", " ", str(name)).strip().casefold()


# Ecliptic latitudes (barycentric true ecliptic of J2000) of the STANDARDS, computed with astropy once.
ECLIPTIC_LATITUDES = (70.014579, 55.930878, -66.431824, 56.432686, -65.441101, -65.848372)

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SOURCE_NAME = "Mizuki et al. 2026"
SOURCE_REFERENCE = (
    "Mizuki et al. 2026, SPIE, 'The Roman Coronagraph Community Participation Program: "
    "calibration strategy for the Mueller matrix using on-sky sources', Table 1"
)

# name, RA, Dec (deg), d (pc), type, V, BP-RP, p_B1 ± σ, p_B4 ± σ (%), EVPA ± σ (deg)
STANDARDS = [
    (
        "TYC 3963-164-1",
        312.955,
        59.904,
        248.2,
        "Star",
        10.98,
        0.82,
        (0.098, 0.021),
        (0.081, 0.017),
        (78.7, 6.5),
    ),
    (
        "TYC 3152-569-1",
        305.989,
        39.095,
        1242.8,
        "Star",
        11.60,
        0.97,
        (4.150, 0.196),
        (3.111, 0.210),
        (64.9, 0.2),
    ),
    (
        "Glass C",
        165.798,
        -77.351,
        280.8,
        "TTauri*",
        11.48,
        2.02,
        (6.734, 0.126),
        (6.288, 0.170),
        (126.9, 0.9),
    ),
    ("HD 175634", 283.716, 33.981, 353.2, "Star", 7.68, -0.07, (0.104, 0.039), (0.087, 0.033), (105.5, 10.4)),
    ("CD-75 527", 168.228, -75.870, 730.9, "Star", 9.14, 1.60, (2.441, 0.056), (2.295, 0.074), (116.8, 0.6)),
    ("HD 98143", 168.820, -77.518, 268.4, "Star", 7.59, 0.90, (8.083, 0.054), (6.938, 0.093), (131.2, 0.7)),
]

# name, scenario, description, calibrator noise (%), dithered, members (weak first)
SETS = [
    (
        "fpm",
        "fpm",
        "Coronagraphic (FPM) configuration, faint standards (Mizuki et al. 2026)",
        None,
        True,
        ["TYC 3963-164-1", "TYC 3152-569-1", "Glass C"],
    ),
    (
        "nd",
        "nd",
        "Neutral-density filter configuration, bright standards (Mizuki et al. 2026)",
        None,
        True,
        ["HD 175634", "CD-75 527", "HD 98143"],
    ),
]
# Zellem et al. (2022) reference scenario: fixed values, the same in both bands.
ZELLEM = (
    "zellem22",
    "reference",
    "Reference scenario of Zellem et al. (2022)",
    0.10,
    False,
    [
        ("Zellem22 weak", 0.0, 0.0, 30.0, 0.0),
        ("Zellem22 polarized 1", 2.7, 0.1, 91.0, 1.0),
        ("Zellem22 polarized 2", 4.3, 0.1, 32.0, 1.0),
    ],
)

stars = sa.table(
    "stars",
    sa.column("id", sa.Integer),
    sa.column("name", sa.String),
    sa.column("ra_deg", sa.Float),
    sa.column("dec_deg", sa.Float),
    sa.column("ecl_lat_deg", sa.Float),
    sa.column("distance_pc", sa.Float),
    sa.column("object_type", sa.String),
    sa.column("v_mag", sa.Float),
    sa.column("bp_rp", sa.Float),
    sa.column("created_at", sa.DateTime),
    sa.column("updated_at", sa.DateTime),
)
identifiers = sa.table(
    "identifiers",
    sa.column("star_id", sa.Integer),
    sa.column("name", sa.String),
    sa.column("normalized", sa.String),
)
sources = sa.table(
    "sources",
    sa.column("id", sa.Integer),
    sa.column("kind", sa.String),
    sa.column("name", sa.String),
    sa.column("reference", sa.Text),
    sa.column("ingested_at", sa.DateTime),
)
fits = sa.table(
    "fits",
    sa.column("id", sa.Integer),
    sa.column("star_id", sa.Integer),
    sa.column("source_id", sa.Integer),
    sa.column("method", sa.String),
    sa.column("is_current", sa.Boolean),
    sa.column("created_at", sa.DateTime),
    sa.column("status", sa.String),
    sa.column("reason", sa.Text),
    sa.column("pa", sa.Float),
    sa.column("pa_err", sa.Float),
)
predictions = sa.table(
    "band_predictions",
    sa.column("fit_id", sa.Integer),
    sa.column("band", sa.String),
    sa.column("p", sa.Float),
    sa.column("p_err", sa.Float),
    sa.column("pa", sa.Float),
    sa.column("pa_err", sa.Float),
)
sets = sa.table(
    "calibrator_sets",
    sa.column("id", sa.Integer),
    sa.column("name", sa.String),
    sa.column("scenario", sa.String),
    sa.column("description", sa.Text),
    sa.column("builtin", sa.Boolean),
    sa.column("calibrator_noise_pct", sa.Float),
    sa.column("dither", sa.Boolean),
    sa.column("created_at", sa.DateTime),
)
members = sa.table(
    "calibrator_set_members",
    sa.column("set_id", sa.Integer),
    sa.column("position", sa.Integer),
    sa.column("role", sa.String),
    sa.column("star_id", sa.Integer),
    sa.column("label", sa.String),
    sa.column("p_pct", sa.Float),
    sa.column("p_err_pct", sa.Float),
    sa.column("pa_deg", sa.Float),
    sa.column("pa_err_deg", sa.Float),
)


def _insert(connection, table, values) -> int:
    return connection.execute(table.insert().values(**values).returning(table.c.id)).scalar_one()


def _insert_published_fit(connection, star_id, source_id, now, *, b1, b4, evpa) -> None:
    """The published Band 1/4 prediction of a built-in star: current unless the star has a current fit."""
    current = connection.execute(
        sa.select(sa.func.count()).select_from(fits).where(fits.c.star_id == star_id, fits.c.is_current)
    ).scalar_one()
    fit_id = _insert(
        connection,
        fits,
        {
            "star_id": star_id,
            "source_id": source_id,
            "method": "published",
            "is_current": current == 0,
            "created_at": now,
            "status": "published",
            "reason": "published Band 1/4 prediction (Mizuki et al. 2026, Table 1)",
            "pa": evpa[0],
            "pa_err": evpa[1],
        },
    )
    for band, (p, p_err) in (("1", b1), ("4", b4)):
        connection.execute(
            predictions.insert().values(
                fit_id=fit_id, band=band, p=p, p_err=p_err, pa=evpa[0], pa_err=evpa[1]
            )
        )


def upgrade() -> None:
    connection = op.get_bind()
    now = datetime.now(UTC)
    source_id = _insert(
        connection,
        sources,
        {"kind": "literature", "name": SOURCE_NAME, "reference": SOURCE_REFERENCE, "ingested_at": now},
    )
    betas = ECLIPTIC_LATITUDES
    star_ids = {}
    for (name, ra, dec, dist, otype, v, bprp, b1, b4, evpa), beta in zip(STANDARDS, betas, strict=True):
        existing = connection.execute(
            sa.select(identifiers.c.star_id).where(identifiers.c.normalized == normalize_identifier(name))
        ).scalar_one_or_none()
        if existing is not None:
            # A user loaded this star before upgrading, or it stayed through a downgrade because it was
            # observed: keep the star and its current fit, and give it back its published prediction.
            star_ids[name] = existing
            _insert_published_fit(connection, existing, source_id, now, b1=b1, b4=b4, evpa=evpa)
            continue
        star_id = _insert(
            connection,
            stars,
            {
                "name": name,
                "ra_deg": ra,
                "dec_deg": dec,
                "ecl_lat_deg": float(beta),
                "distance_pc": dist,
                "object_type": otype,
                "v_mag": v,
                "bp_rp": bprp,
                "created_at": now,
                "updated_at": now,
            },
        )
        connection.execute(
            identifiers.insert().values(star_id=star_id, name=name, normalized=normalize_identifier(name))
        )
        star_ids[name] = star_id
        _insert_published_fit(connection, star_id, source_id, now, b1=b1, b4=b4, evpa=evpa)
    for set_name, scenario, description, noise, dither, names in SETS:
        set_id = _insert(
            connection,
            sets,
            {
                "name": set_name,
                "scenario": scenario,
                "description": description,
                "builtin": True,
                "calibrator_noise_pct": noise,
                "dither": dither,
                "created_at": now,
            },
        )
        for position, name in enumerate(names, start=1):
            connection.execute(
                members.insert().values(
                    set_id=set_id,
                    position=position,
                    role="weak" if position == 1 else "polarized",
                    star_id=star_ids[name],
                )
            )
    set_name, scenario, description, noise, dither, values = ZELLEM
    set_id = _insert(
        connection,
        sets,
        {
            "name": set_name,
            "scenario": scenario,
            "description": description,
            "builtin": True,
            "calibrator_noise_pct": noise,
            "dither": dither,
            "created_at": now,
        },
    )
    for position, (label, p, p_err, pa, pa_err) in enumerate(values, start=1):
        connection.execute(
            members.insert().values(
                set_id=set_id,
                position=position,
                role="weak" if position == 1 else "polarized",
                label=label,
                p_pct=p,
                p_err_pct=p_err,
                pa_deg=pa,
                pa_err_deg=pa_err,
            )
        )


def downgrade() -> None:
    connection = op.get_bind()
    names = [s[0] for s in SETS] + [ZELLEM[0]]
    connection.execute(sets.delete().where(sets.c.name.in_(names)))  # members cascade
    source_id = connection.execute(
        sa.select(sources.c.id).where(sources.c.name == SOURCE_NAME)
    ).scalar_one_or_none()
    if source_id is None:
        return
    builtin_star_ids = (
        connection.execute(
            sa.select(fits.c.star_id).where(fits.c.source_id == source_id, fits.c.method == "published")
        )
        .scalars()
        .all()
    )
    connection.execute(fits.delete().where(fits.c.source_id == source_id))  # predictions cascade
    connection.execute(sources.delete().where(sources.c.id == source_id))
    for star_id in builtin_star_ids:
        measurements = sa.table("measurements", sa.column("star_id", sa.Integer))
        set_members = sa.table("calibrator_set_members", sa.column("star_id", sa.Integer))
        in_use = any(
            connection.execute(
                sa.select(sa.func.count()).select_from(t).where(t.c.star_id == star_id)
            ).scalar_one()
            for t in (measurements, fits, set_members)
        )
        if not in_use:
            connection.execute(stars.delete().where(stars.c.id == star_id))  # identifiers cascade
