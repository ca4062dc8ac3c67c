"""Sources (literature catalogs, observing nights, user files), their files and their measurements."""

from __future__ import annotations

from typing import Any

from sqlalchemy import bindparam, case, delete, insert, select, update
from sqlalchemy.orm import selectinload

from polstd.catalog.identifiers import normalize_identifier
from polstd.db import tables
from polstd.db.models import Measurement, Source, SourceFile
from polstd.db.records import (
    MeasurementRecord,
    SelectionMeasurement,
    SourceFileRecord,
    SourceRecord,
)
from polstd.db.repositories.common import (
    Repository,
    bulk_insert,
    chunks,
    columns_of,
    insert_columns,
    plain_rows,
)
from polstd.polarimetry.fit_inputs import FIT_KINDS, FitInput, FitMeasurement

SOURCE_COLUMNS = (
    "id",
    "kind",
    "name",
    "reference",
    "bibcode",
    "instrument",
    "telescope",
    "site",
    "night_date",
    "constants_version",
    "meta",
    "ingested_at",
)
MEASUREMENT_COLUMNS = (
    "id",
    "star_id",
    "source_id",
    "filter_name",
    "wavelength_nm",
    "q",
    "u",
    "q_err",
    "u_err",
    "p",
    "p_err",
    "pa",
    "pa_err",
    "epoch",
    "set_number",
    "kind",
    "original_reference",
    "constants_version",
    "flags",
)
FIT_MEASUREMENT_COLUMNS = (
    "filter_name",
    "wavelength_nm",
    "q",
    "u",
    "q_err",
    "u_err",
    "p",
    "p_err",
    "pa",
    "id",
    "epoch",
    "original_reference",
)


def fit_inputs_query(star_ids: list[int]):
    """The fit-relevant measurements of the stars, with their sources' names: each star's in id order, read
    through the star_id index (ordered by id alone, SQLite scanned the whole table for every chunk of stars,
    which made a streamed ingest's refits quadratic in the catalog's size)."""
    table, sources = tables.measurements, tables.sources  # Core: no ORM row handling per measurement
    return (
        select(
            table.c.star_id,
            *(table.c[c] for c in FIT_MEASUREMENT_COLUMNS),
            sources.c.name,
            table.c.constants_version,
        )
        .join(sources, sources.c.id == table.c.source_id)
        .where(table.c.star_id.in_(star_ids), table.c.kind.in_(FIT_KINDS))
        .order_by(table.c.star_id, table.c.id)
    )


def source_record(source: Source) -> SourceRecord:
    return SourceRecord(
        **columns_of(source, SOURCE_COLUMNS),
        files=tuple(SourceFileRecord(f.file_name, f.sha256) for f in source.files),
    )


def measurement_record(m, with_names: bool) -> MeasurementRecord:
    """The record of a row of :data:`_MEASUREMENTS` (its star's and source's names, and the source's night,
    when ``with_names``)."""
    names: dict[str, Any] = (
        {"star_name": m.star_name, "source_name": m.source_name, "night_date": m.night_date}
        if with_names
        else {}
    )
    return MeasurementRecord(**columns_of(m, MEASUREMENT_COLUMNS), **names)


#: Measurements with the names of their stars and sources, and the night of a source that is a HONIR night
#: (Core: a star page reads them without the ORM, and its nights with them).
_MEASUREMENTS = (
    select(
        *(tables.measurements.c[name] for name in MEASUREMENT_COLUMNS),
        tables.stars.c.name.label("star_name"),
        tables.sources.c.name.label("source_name"),
        case((tables.sources.c.kind == "night", tables.sources.c.night_date)).label("night_date"),
    )
    .join(tables.stars, tables.stars.c.id == tables.measurements.c.star_id)
    .join(tables.sources, tables.sources.c.id == tables.measurements.c.source_id)
)

#: The measurements of some stars, in id order (of some kinds only): built once, with expanding parameters (a
#: star page asks on every request).
_MEASUREMENTS_OF_STARS = _MEASUREMENTS.where(
    tables.measurements.c.star_id.in_(bindparam("star_ids", expanding=True))
).order_by(tables.measurements.c.id)
_MEASUREMENTS_OF_STARS_OF_KINDS = _MEASUREMENTS_OF_STARS.where(
    tables.measurements.c.kind.in_(bindparam("kinds", expanding=True))
)


class SourceRepository(Repository):
    """Sources and the files they were ingested from."""

    def by_name(self, name: str, *, lock: bool = False) -> SourceRecord | None:
        """The source called ``name``; with ``lock``, its row is locked first (``FOR UPDATE`` on PostgreSQL,
        until the transaction ends), so that a concurrent replacer of the same source waits for this one to
        commit and then reads, and deletes, everything it stored (under READ COMMITTED each statement sees
        what was committed when it began). SQLite writers already take turns (``BEGIN IMMEDIATE``)."""
        if lock:
            self.session.execute(select(Source.id).where(Source.name == name).with_for_update()).all()
        source = self.session.scalars(
            select(Source).where(Source.name == name).options(selectinload(Source.files))
        ).one_or_none()
        return None if source is None else source_record(source)

    def by_file_sha(self, sha256: str) -> SourceRecord | None:
        """The source that has ingested a file with this content, if any."""
        source_id = self.session.scalars(
            select(SourceFile.source_id).where(SourceFile.sha256 == sha256)
        ).first()
        if source_id is None:
            return None
        return source_record(
            self.session.scalars(
                select(Source).where(Source.id == source_id).options(selectinload(Source.files))
            ).one()
        )

    def create(self, *, kind: str, name: str, **values: Any) -> int:
        """A new source; returns its id."""
        source = Source(kind=kind, name=name, **values)
        self.session.add(source)
        self.session.flush()
        return source.id

    def update(self, source_id: int, **values: Any) -> None:
        self.session.execute(update(Source).where(Source.id == source_id).values(**values))

    def add_files(self, source_id: int, files: list[tuple[str, str]]) -> None:
        """Record (file name, SHA-256) pairs for a source."""
        if files:
            self.session.execute(
                insert(SourceFile),
                [{"source_id": source_id, "file_name": name, "sha256": sha} for name, sha in files],
            )

    def delete_contents(self, source_id: int) -> list[int]:
        """Remove a source's measurements and file records (for --replace); returns the affected star ids.

        The caller holds the source's row lock (``by_name(name, lock=True)``): it is what keeps a concurrent
        replacer's delete-then-insert from interleaving with this one on PostgreSQL."""
        star_ids = sorted(
            set(self.session.scalars(select(Measurement.star_id).where(Measurement.source_id == source_id)))
        )
        self.session.execute(delete(Measurement).where(Measurement.source_id == source_id))
        self.session.execute(delete(SourceFile).where(SourceFile.source_id == source_id))
        return star_ids

    def nights(self) -> list[SourceRecord]:
        """Ingested observing nights, newest first, with their files."""
        table, files = tables.sources, tables.source_files
        query = select(*(table.c[c] for c in SOURCE_COLUMNS)).where(table.c.kind == "night")
        rows = self.core.execute(query.order_by(table.c.night_date.desc(), table.c.id.desc())).all()
        by_source: dict[int, list[SourceFileRecord]] = {row.id: [] for row in rows}
        for chunk in chunks(list(by_source)):
            for source_id, file_name, sha256 in self.core.execute(
                select(files.c.source_id, files.c.file_name, files.c.sha256)
                .where(files.c.source_id.in_(chunk))
                .order_by(files.c.id)
            ):
                by_source[source_id].append(SourceFileRecord(file_name, sha256))
        return [
            SourceRecord(**columns_of(row, SOURCE_COLUMNS), files=tuple(by_source[row.id])) for row in rows
        ]


class MeasurementRepository(Repository):
    """Measurements of stars."""

    def insert(self, rows: list[dict[str, Any]]) -> None:
        """Bulk-insert measurements (column values as in the schema)."""
        if rows:
            bulk_insert(self.core, tables.measurements, rows)

    def insert_columns(self, columns: dict[str, list[Any]], count: int) -> None:
        """Bulk-insert ``count`` measurements given column by column (column → values)."""
        insert_columns(self.core, tables.measurements, columns, count)

    def set_errors(self) -> list[tuple[float | None, float | None, float | None]]:
        """(V of the star, q error, u error) of every HONIR set row (kind ``set``), percent."""
        m, s = tables.measurements, tables.stars
        query = (
            select(s.c.v_mag, m.c.q_err, m.c.u_err).join(s, s.c.id == m.c.star_id).where(m.c.kind == "set")
        )
        return [(row.v_mag, row.q_err, row.u_err) for row in self.core.execute(query)]

    def of_stars(
        self, star_ids, kinds: tuple[str, ...] | None = None, with_names: bool = True
    ) -> dict[int, list[MeasurementRecord]]:
        """Measurements of the stars grouped by star (only of ``kinds`` when given), in id order."""
        grouped: dict[int, list[MeasurementRecord]] = {int(i): [] for i in star_ids}
        query, only = (
            (_MEASUREMENTS_OF_STARS, {})
            if kinds is None
            else (_MEASUREMENTS_OF_STARS_OF_KINDS, {"kinds": list(kinds)})
        )
        for chunk in chunks(list(grouped)):
            for m in self.core.execute(query, {"star_ids": chunk, **only}):
                grouped[m.star_id].append(measurement_record(m, with_names))
        return grouped

    def of_source(self, source_id: int) -> list[MeasurementRecord]:
        """A source's measurements with their stars' names."""
        table = tables.measurements
        return [
            measurement_record(m, True)
            for m in self.core.execute(
                _MEASUREMENTS.where(table.c.source_id == source_id).order_by(
                    table.c.star_id, table.c.filter_name, table.c.kind, table.c.set_number
                )
            )
        ]

    def counts_of_source(self, source_id: int) -> tuple[int, int]:
        """(stars, sets) of a source."""
        rows = self.session.execute(
            select(Measurement.star_id, Measurement.kind).where(Measurement.source_id == source_id)
        ).all()
        return len({r.star_id for r in rows}), sum(r.kind == "set" for r in rows)

    def keys(self, star_ids) -> dict[tuple[int, str, str], tuple]:
        """(star, filter, normalized original reference) → (p, p_err, pa, pa_err) of the stored measurements."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            for row in self.session.execute(
                select(
                    Measurement.star_id,
                    Measurement.filter_name,
                    Measurement.original_reference,
                    Measurement.p,
                    Measurement.p_err,
                    Measurement.pa,
                    Measurement.pa_err,
                ).where(Measurement.star_id.in_(chunk))
            ):
                if row[2] is not None:
                    out[(row[0], row[1], normalize_identifier(row[2]))] = tuple(row[3:])
        return out

    def fit_inputs(self, stars: dict[int, tuple]) -> list[FitInput]:
        """The fit-relevant measurements of the stars (``stars``: id → (name, BP−RP, spectral type, object
        type)), with their sources and constants versions."""
        ids = sorted(stars)
        grouped: dict[int, list[FitMeasurement]] = {i: [] for i in ids}
        for chunk in chunks(ids):
            make = FitMeasurement._make  # a row slice to a named tuple: a third faster than unpacking it
            for row in plain_rows(self.core, fit_inputs_query(chunk)):
                grouped[row[0]].append(make(row[1:]))
        return [
            FitInput(
                i,
                stars[i][0],
                stars[i][1],
                stars[i][2],
                measurements=tuple(grouped[i]),
                object_type=stars[i][3],
            )
            for i in ids
        ]

    def filters_of(self, star_ids) -> dict[int, set[str]]:
        """The filters each star has been measured in."""
        out: dict[int, set[str]] = {}
        for chunk in chunks([int(i) for i in star_ids]):
            for star_id, filter_name in self.session.execute(
                select(Measurement.star_id, Measurement.filter_name)
                .where(Measurement.star_id.in_(chunk), Measurement.kind.in_(FIT_KINDS))
                .distinct()
            ):
                out.setdefault(star_id, set()).add(filter_name)
        return out

    def for_selection(self) -> list[SelectionMeasurement]:
        table = tables.measurements  # Core columns: the whole table is read, without the ORM's row handling
        rows = self.core.execute(
            select(
                table.c.star_id, table.c.p, table.c.p_err, table.c.original_reference, table.c.source_id
            ).where(table.c.kind.in_(FIT_KINDS))
        ).all()
        return [SelectionMeasurement(*r) for r in rows]
