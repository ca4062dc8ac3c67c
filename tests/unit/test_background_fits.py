"""The background fit worker's packing: a block's inputs and fits cross between the processes as plain tuples
and come back exactly as they were, whatever mix of statuses (and so of columns) the block holds; their
provenance and covariance as the JSON text the database would have written for them."""

import dataclasses
import datetime as dt
import gc
import json
import pickle

from polstd.json_text import JSONText, decoded
from polstd.polarimetry import star_fits
from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
from polstd.polarimetry.star_fits import (
    _fit_in_background,
    _packed_fits,
    _packed_inputs,
    _unpacked_fits,
    fit_values_many,
    make_design_factory,
)

EPOCH = dt.datetime(2026, 1, 2, tzinfo=dt.UTC)


def _measurement(band, p, p_err, pa, k):
    return FitMeasurement(band, None, None, None, None, None, p, p_err, pa, k, EPOCH, "ref", "survey", "c1")


STARS = [
    FitInput(1, "one band", None, None, (_measurement("V", 1.0, 0.05, 30.0, 1), _measurement("V", 1.1, 0.05, 31.0, 2))),
    FitInput(2, "no uncertainty", None, None, (_measurement("V", 1.0, None, 30.0, 3),)),
    FitInput(3, "no measurement", 0.4, "G2V", ()),
    FitInput(4, "three bands", 0.5, None, tuple(_measurement(b, p, 0.05, 30.0, 4 + k) for k, (b, p) in
                                               enumerate([("V", 1.0), ("R", 1.2), ("I", 1.1)])), "Star"),
]  # fmt: skip


JSON_VALUES = ("provenance", "covariance")


def _serialized(fits):
    """The fits with their JSON values as the text ``json.dumps`` makes (what SQLAlchemy writes on SQLite)."""
    return [
        dataclasses.replace(
            f, values={k: json.dumps(v) if k in JSON_VALUES else v for k, v in f.values.items()}
        )
        for f in fits
    ]


def _check_json_text(fits, made_here) -> None:
    for fit, original in zip(fits, made_here, strict=True):
        for key in set(JSON_VALUES) & fit.values.keys():
            assert type(fit.values[key]) is JSONText
            assert decoded(fit.values[key]) == original.values[key]


def test_fits_come_back_as_they_were_made_whatever_their_columns():
    fits = fit_values_many(STARS, "1.15", make_design_factory(None), "test")
    assert len({tuple(f.values) for f in fits}) > 1  # the block mixes fits with and without a model
    assert any("covariance" in f.values for f in fits) and any("provenance" in f.values for f in fits)
    packed = pickle.loads(pickle.dumps(_packed_fits(fits)))
    unpacked = _unpacked_fits(packed)
    assert unpacked == _serialized(fits)
    _check_json_text(unpacked, fits)


def test_the_worker_fits_the_packed_inputs_as_they_are_fitted_here():
    here = fit_values_many(STARS, "1.15", make_design_factory(None), "test")
    packed = pickle.loads(pickle.dumps(_packed_inputs(STARS)))
    there = _unpacked_fits(_fit_in_background(packed, "1.15", None, "test"))
    assert there == _serialized(here)
    _check_json_text(there, here)


def test_the_fits_run_with_the_cyclic_collector_paused_and_set_it_back(monkeypatch):
    """A block's fits run without the cyclic collector (its scans of the block's live objects cost a third of
    the fits' time), and it is on again afterwards."""
    enabled_while_fitting = []
    original = star_fits.star_fit

    def observed(*args, **kwargs):
        enabled_while_fitting.append(gc.isenabled())
        return original(*args, **kwargs)

    monkeypatch.setattr(star_fits, "star_fit", observed)
    assert gc.isenabled()
    fit_values_many(STARS, "1.15", make_design_factory(None), "test")
    assert enabled_while_fitting and not any(enabled_while_fitting)
    assert gc.isenabled()
