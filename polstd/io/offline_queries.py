"""The files of an offline archive query: the ADQL and the table it uploads, written whole or not at all."""

from __future__ import annotations

from pathlib import Path

from astropy.table import Table

from polstd.io.atomic import write_text, write_with


def write_query_files(path: str | Path, comment: str, adql: str, upload: Table) -> tuple[Path, Path]:
    """Write ``-- comment`` and ``adql`` to ``path`` and the upload table to ``path`` with ``.upload.vot``
    (the comment names that file: give it ``{upload}``).  Both are regenerated at will, so an existing regular
    file is replaced; returns the two paths."""
    path = Path(path).expanduser()
    upload_path = path.with_suffix(".upload.vot")
    write_with(
        upload_path,
        lambda temporary: upload.write(temporary, format="votable", overwrite=True),
        overwrite=True,
    )
    write_text(path, f"-- {comment.format(upload=upload_path.name)}\n{adql}\n", overwrite=True)
    return path, upload_path
