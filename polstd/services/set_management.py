"""Creating, validating, showing and deleting calibrator sets (``polstd set ...``)."""

from __future__ import annotations

from dataclasses import dataclass

from polstd import criteria
from polstd.budget.inputs import ROLES
from polstd.errors import InputError
from polstd.polarimetry.passbands import cgi_band
from polstd.services.set_values import SetSummary, summarize

SCENARIOS = tuple(criteria.SCENARIO_SAMPLES)


@dataclass
class SetCreation:
    """The new set and any warnings (a brightness check overridden with --force)."""

    name: str
    warnings: list[str]


def brightness_problem(star, scenario: str) -> str | None:
    """Why a catalog star does not suit the scenario's brightness (:func:`polstd.criteria.brightness_problem`)."""
    return criteria.brightness_problem(star.name, star.gaia_g, star.v_mag, scenario)


def _checked_name(uow, name: str) -> str:
    name = name.strip()
    if not name:
        raise InputError("a set needs a name", field="name")
    if name.casefold() in uow.sets.names():
        raise InputError(f"a calibrator set called {name!r} exists already", field="name")
    return name


def _member_problems(star, role: str, value, scenario: str, band: str) -> tuple[list[str], list[str]]:
    """(problems that refuse the member, problems --force may keep) of one member."""
    if value is None:
        return [f"{star.name} has no prediction in Band {band}: fit it first ('polstd fit')"], []
    hard = []
    found = criteria.polarization_class(value.p)
    if found != role:
        hard.append(
            f"{star.name} is {found} in Band {band} (p = {value.p:.3f} ± {value.p_err:.3f} %), not {role} "
            f"(weak: p ≤ {criteria.WEAK_MAX_PCT} %, polarized: p ≥ {criteria.POLARIZED_MIN_PCT} %)"
        )
    brightness = brightness_problem(star, scenario)
    return hard, [brightness] if brightness else []


def _variability_warnings(uow, stars) -> list[str]:
    fits = uow.fits.current([s.id for s in stars])
    out = []
    for star in stars:
        fit = fits.get(star.id)
        reason = (fit.provenance or {}).get("variable") if fit is not None else None
        if reason or (fit is not None and "variable" in fit.flag_list):
            out.append(f"{star.name} is flagged variable ({reason or 'variable'}): its value may not hold")
    return out


def create_in(
    uow,
    name: str,
    *,
    scenario: str,
    band: int | str,
    weak: str,
    polarized: list[str],
    force: bool = False,
    description: str | None = None,
) -> SetCreation:
    """Validate and store a set in the caller's open unit of work (see :func:`create_set`)."""
    name = _checked_name(uow, name)
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}: fpm or nd", field="scenario")
    top_hat = cgi_band(band)
    if len(polarized) != 2:
        raise InputError(f"a set has exactly two polarized stars, got {len(polarized)}", field="polarized")
    stars = [uow.stars.get(n) for n in [weak, *polarized]]
    if len({s.id for s in stars}) != 3:
        raise InputError("the three members must be different stars", field="polarized")
    values = uow.fits.band_values([s.id for s in stars], (top_hat.name,))
    hard, soft, blamed = [], [], []
    for star, role in zip(stars, ROLES, strict=True):
        refused, forgivable = _member_problems(
            star, role, values[star.id].get(top_hat.name), scenario, top_hat.name
        )
        hard += refused
        soft += forgivable
        blamed += [role] * len(refused)
    if hard or (soft and not force):
        problems = hard + [s + (" (--force keeps it)" if not force else "") for s in soft]
        # the option of the first member refused (a polarized star given as the weak one is --weak's fault)
        raise InputError("; ".join(problems), field=blamed[0] if hard else "force")
    uow.sets.add(
        name=name,
        scenario=scenario,
        band=top_hat.name,
        star_ids=[s.id for s in stars],
        description=description,
    )
    return SetCreation(name, soft + _variability_warnings(uow, stars))


def create_set(
    uow,
    name: str,
    *,
    scenario: str,
    band: int | str,
    weak: str,
    polarized: list[str],
    force: bool = False,
    description: str | None = None,
    by: str | None = None,
) -> SetCreation:
    """Validate and store a set: one weak and two polarized stars, the scenario's brightness, and a
    prediction in the band for every member (``force`` turns brightness problems into warnings); ``by``:
    the account that asked (the service's audit log)."""
    with uow.writes():
        created = create_in(
            uow,
            name,
            scenario=scenario,
            band=band,
            weak=weak,
            polarized=polarized,
            force=force,
            description=description,
        )
        if by is not None:
            uow.audit.add(by, "create", f"set {created.name}", {"weak": weak, "polarized": list(polarized)})
        uow.commit()
    return created


SET_FIELDS = ("name", "scenario", "band", "weak", "polarized", "description", "force")


def create_set_from(uow, body: dict, *, by: str | None = None) -> dict:
    """:func:`create_set` from a JSON object (``POST /api/v1/sets``): ``{"name", "scenario", "band", "weak",
    "polarized": [two names], "description"?, "force"?}`` → ``{"name", "warnings"}``."""
    if not isinstance(body, dict):
        raise InputError("the body must be a JSON object", field="body")
    for key in body:
        if key not in SET_FIELDS:
            raise InputError(f"unknown field (known: {', '.join(SET_FIELDS)})", field=key)
    for key in ("name", "scenario", "band", "weak", "polarized"):
        if key not in body:
            raise InputError("is required", field=key)
    polarized = body["polarized"]
    if not isinstance(polarized, list) or not all(isinstance(p, str) for p in polarized):
        raise InputError("a list of star names", field="polarized")
    created = create_set(
        uow,
        str(body["name"]),
        scenario=str(body["scenario"]),
        band=body["band"],
        weak=str(body["weak"]),
        polarized=polarized,
        force=bool(body.get("force", False)),
        description=body.get("description"),
        by=by,
    )
    return {"name": created.name, "warnings": created.warnings}


def delete_set(uow, name: str, *, by: str | None = None) -> None:
    """Delete a user set; the built-in ones stay.  ``by``: the account that asked (the audit log)."""
    with uow.writes():
        calibrator_set = uow.sets.get(name)
        if calibrator_set.builtin:
            raise InputError(f"{calibrator_set.name} is a built-in set and cannot be deleted", field="name")
        uow.sets.delete(calibrator_set.id)
        if by is not None:
            uow.audit.add(by, "delete", f"set {calibrator_set.name}")
        uow.commit()


def show_set(uow, name: str, values: str | None = None) -> SetSummary:
    """The set's summary (its values in every band, in the value mode ``values``)."""
    with uow:
        return summarize(uow, uow.sets.get(name), values)


def sets_containing(uow, star_name: str) -> list[str]:
    """The names of the sets that have ``star_name`` (a canonical name) as a member."""
    with uow:
        return list(uow.sets.names_with_member(star_name))
