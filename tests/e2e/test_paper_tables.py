"""The transcription of the paper's Tables 3 and 4 that the validation page compares with: complete, and
every line explained by a note that exists (written, or computed at every build)."""

import importlib.util

from helpers import REPO


def _module():
    spec = importlib.util.spec_from_file_location(
        "paper_validation", REPO / "docs" / "_ext" / "paper_validation.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_column_has_every_line_and_every_line_a_note():
    pv = _module()
    assert set(pv.PAPER) == {(s, b) for s, b, _ in pv.COLUMNS}
    for (set_name, _band), column in pv.PAPER.items():
        assert len(column["cbe"]) == len(column["rms"]) == len(pv.ROWS) == 12
        assert isinstance(column["total"], float) and isinstance(column["offset"], float)
        for _label, term, index in pv.ROWS:
            for letter in pv.note_for(set_name, term, index).split(", "):
                assert letter in pv.NOTES or letter in pv.COMPUTED_NOTES
    # The paper's Band 1 FPM column, as printed.
    assert pv.PAPER[("fpm", 1)]["rms"][9] == 0.60 and pv.PAPER[("fpm", 1)]["total"] == 1.81
