"""Mission profiles: the distribution the synthetic-flight generator draws from.

A :class:`Profile` holds every parameter of :func:`tolsynth.sim.flights.generate_flight`'s
random flight: the ground alignment, the take-off and initial climb, the cruise speeds and
altitude band, the start-point box, the turn, climb/descent and speed-change envelopes, the
manoeuvre mix and the leg lengths. A range ``(lo, hi)`` is drawn uniformly, independently
for each use (``lo == hi`` fixes the value). A flight of a profile is

    rest (alignment) → take-off run → rotation and initial climb to ``initial_climb_m``
    → until the end: a gap of ``gap_s``, then one manoeuvre drawn from ``mix``
      (turn, S-turn, climb/descent, climbing turn, speed change, straight leg).

Named profiles (:data:`PROFILES`; :data:`DESCRIPTIONS` has one line each):

* ``default`` — the generator as it always was (all flights before profiles existed are
  these; same seed → the same bits): a general manoeuvring aircraft anywhere within ±75°
  latitude, 60–250 m/s, banks 15–60°, climbs and descents between ~600 m and ~11 km above
  the field, every kind of manoeuvre often.
* ``airliner`` — a jet transport (A320/B737 class): long climb (180–220 m/s true
  airspeed) to a 10–12 km cruise, 200–250 m/s, gentle 15–25° bank turns at 2–4 deg/s roll rate, step
  climbs/descents at 1.5–3°, long straight legs (5–20 min), few manoeuvres.
* ``regional_turboprop`` — an ATR 72/Dash 8 class turboprop on short sectors: 3–7 km
  above the field, 110–160 m/s, moderate turns up to 30°, frequent climbs and descents
  (2–5°), more speed changes.
* ``low_level_survey`` — an aerial-survey aircraft (Caravan/King Air class) flying
  photogrammetry or magnetometer lines: 300–1 500 m above the field, 60–90 m/s, straight
  survey lines of 2–10 min joined by 180° procedure turns at 20–45° bank.

``strict_band`` (True for the three new profiles, False for ``default``) makes the planner
keep the height above the field inside ``altitude_band_m`` after the initial climb: the
initial climb's height is integrated from the schedule, and a climb or descent is made
shallower where its shortest form would leave the band. ``default`` keeps the legacy
planning (height of the initial climb estimated at the mean of rotation and climb speed; a
descent may end a little below the band's floor), so that its flights stay bit-identical.

Profiles are frozen and hashable (used in cache keys) and picklable (they travel to the
compute workers inside :class:`tolsynth.compute.source.FlightSource`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from tolsynth.errors import InputError

__all__ = ["Profile", "PROFILES", "DESCRIPTIONS", "MANOEUVRES", "resolve_profile",
           "profile_names"]

#: Manoeuvre kinds in the order of :attr:`Profile.mix`.
MANOEUVRES = ("turn", "s_turn", "vertical", "climbing_turn", "speed", "straight")


def _r(lo: float, hi: float, unit: str, doc: str, lower: float = 0.0,
       upper: float = math.inf, positive: bool = False) -> Any:
    """A range field (lo, hi) with its unit, meaning and accepted bounds."""
    return field(default=(float(lo), float(hi)),
                 metadata={"kind": "range", "unit": unit, "doc": doc, "lower": lower,
                           "upper": upper, "positive": positive})


def _s(value: float, unit: str, doc: str, positive: bool = True) -> Any:
    """A scalar field."""
    return field(default=float(value), metadata={"kind": "scalar", "unit": unit, "doc": doc,
                                                 "positive": positive})


@dataclass(frozen=True)
class Profile:
    """Every parameter of the synthetic-flight distribution (defaults = ``default``).

    Ranges are ``(lo, hi)`` tuples drawn uniformly; units are in the field names and in
    :meth:`describe_fields`. Heights are above the field (the start point's altitude).
    """

    # -- ground, take-off and initial climb
    align_s: tuple[float, float] = _r(60.0, 120.0, "s", "rest on the ground (alignment)")
    takeoff_run_s: tuple[float, float] = _r(30.0, 45.0, "s", "take-off run 0 → rotation "
                                            "speed", positive=True)
    rotation_speed_mps: tuple[float, float] = _r(65.0, 80.0, "m/s", "rotation speed",
                                                 positive=True)
    climb_fpa_deg: tuple[float, float] = _r(6.0, 10.0, "deg", "initial-climb flight-path "
                                            "angle", upper=30.0, positive=True)
    climb_speed_mps: tuple[float, float] = _r(100.0, 150.0, "m/s", "initial-climb speed "
                                              "(reached after rotation)", positive=True)
    climb_accel_s: tuple[float, float] = _r(40.0, 80.0, "s", "acceleration rotation → "
                                            "climb speed", positive=True)
    initial_climb_m: tuple[float, float] = _r(1200.0, 3000.0, "m", "height of the initial "
                                              "climb", positive=True)
    # -- cruise
    cruise_speed_mps: tuple[float, float] = _r(90.0, 240.0, "m/s", "speed-change targets",
                                               positive=True)
    speed_accel_mps2: tuple[float, float] = _r(0.4, 1.5, "m/s^2", "mean acceleration of "
                                               "a speed change", positive=True)
    altitude_band_m: tuple[float, float] = _r(600.0, 15000.0, "m", "height band: climbs "
                                              "stop at max, descents at min")
    direction_band_m: tuple[float, float] = _r(1000.0, 9000.0, "m", "below lo always "
                                               "climb, above hi always descend, else ½:½")
    # -- start point
    lat_deg: tuple[float, float] = _r(-75.0, 75.0, "deg", "start latitude", lower=-75.0,
                                      upper=75.0)
    lon_deg: tuple[float, float] = _r(-180.0, 180.0, "deg", "start longitude",
                                      lower=-180.0, upper=180.0)
    heading_deg: tuple[float, float] = _r(0.0, 360.0, "deg", "initial heading",
                                          lower=-360.0, upper=720.0)
    field_elevation_m: tuple[float, float] = _r(0.0, 1500.0, "m", "start (field) altitude",
                                                lower=-500.0, upper=5000.0)
    # -- turns
    bank_deg: tuple[float, float] = _r(15.0, 60.0, "deg", "bank of turns (lo capped at "
                                       "hi/2; hi = bank limit)", upper=85.0, positive=True)
    roll_rate_dps: tuple[float, float] = _r(3.0, 8.0, "deg/s", "mean roll rate",
                                            positive=True)
    turn_deg: tuple[float, float] = _r(30.0, 360.0, "deg", "heading change of a turn",
                                       positive=True)
    turn_max_s: float = _s(240.0, "s", "longest bank hold of a turn")
    s_turn_deg: tuple[float, float] = _r(22.5, 90.0, "deg", "heading change of an S-turn "
                                         "leg", positive=True)
    s_turn_max_s: float = _s(90.0, "s", "longest bank hold of an S-turn leg")
    s_turn_reversals: tuple[float, float] = _r(1, 3, "", "bank reversals of an S-turn "
                                               "(integers)", lower=1.0, positive=True)
    climbing_turn_bank_factor: float = _s(0.6, "", "bank of a climbing turn / turn bank")
    # -- climbs and descents
    vertical_climb_fpa_deg: tuple[float, float] = _r(3.0, 10.0, "deg", "flight-path angle "
                                                     "of climbs", upper=30.0, positive=True)
    vertical_descent_fpa_deg: tuple[float, float] = _r(3.0, 8.0, "deg", "flight-path angle "
                                                       "of descents (magnitude)", upper=30.0,
                                                       positive=True)
    height_change_m: tuple[float, float] = _r(300.0, 2000.0, "m", "height change of a "
                                              "climb/descent", positive=True)
    fpa_ramp_s: tuple[float, float] = _r(8.0, 15.0, "s", "pitch-over ramp of a climb/"
                                         "descent", positive=True)
    # -- mix and legs
    mix: tuple[float, ...] = field(
        default=(0.28, 0.14, 0.18, 0.12, 0.14, 0.14),
        metadata={"kind": "mix", "unit": "", "doc": "probabilities of " + ", ".join(MANOEUVRES)})
    gap_s: tuple[float, float] = _r(5.0, 30.0, "s", "gap before each manoeuvre")
    straight_s: tuple[float, float] = _r(20.0, 120.0, "s", "length of a straight leg",
                                         positive=True)
    strict_band: bool = field(default=False, metadata={
        "kind": "bool", "unit": "", "doc": "keep the height inside altitude_band_m exactly "
                                           "(module docstring)"})

    def __post_init__(self) -> None:
        _validate(self, "profile")

    # ------------------------------------------------------------------ conversions
    def to_dict(self) -> dict[str, Any]:
        """All fields as TOML-ready values.

        Returns
        -------
        dict of str to Any
            {field: value} in field order, in the fields' units: ranges as ``[lo, hi]``,
            ``mix`` as {manoeuvre: weight}, scalars as numbers or booleans.
        """
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.metadata["kind"] == "range":
                out[f.name] = [v[0], v[1]]
            elif f.metadata["kind"] == "mix":
                out[f.name] = dict(zip(MANOEUVRES, v, strict=True))
            else:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base: Profile | str = "default",
                  where: str = "profile") -> Profile:
        """``base`` (a profile or a name; a ``"base"`` key of ``d`` takes precedence) with
        the fields given in ``d`` replaced. Ranges are ``[lo, hi]`` (or one number for a
        fixed value), ``mix`` a table of some of :data:`MANOEUVRES` (the rest keep the
        base's weights; weights need not sum to 1).

        Parameters
        ----------
        d
            {field: value} overrides in the fields' units, optionally ``base = "<name>"``.
        base
            The profile (or profile name) the overrides apply to.
        where
            Prefix of error messages, e.g. ``"problems/x.toml: [trajectories] profile"``.

        Returns
        -------
        Profile
            The base with the given fields replaced (validated).

        Raises
        ------
        InputError
            One line ``<where>.<key>: ...``: unknown field or profile name, bad value, or a
            profile that cannot fly.
        """
        if not isinstance(d, Mapping):
            raise InputError(f"{where}: must be a profile name or a table, got {d!r}")
        d = dict(d)
        if "base" in d:
            b = d.pop("base")
            if not isinstance(b, str):
                raise InputError(f"{where}.base: must be a profile name "
                                 f"({', '.join(PROFILES)}), got {b!r}")
            base = _named(b, f"{where}.base")
        elif isinstance(base, str):
            base = _named(base, f"{where}.base")
        known = {f.name: f for f in fields(cls)}
        changes: dict[str, Any] = {}
        for key, value in d.items():
            if key not in known:
                import difflib

                close = difflib.get_close_matches(key, list(known) + ["base"], n=1)
                hint = (f" (did you mean {close[0]!r}?)" if close
                        else f" (allowed: base, {', '.join(known)})")
                raise InputError(f"{where}.{key}: unknown profile field{hint}")
            changes[key] = _read_value(known[key], value, getattr(base, key), f"{where}.{key}")
        try:
            return replace(base, **changes) if changes else base
        except InputError as exc:           # raised by __post_init__ as 'profile.<key>: ...'
            raise InputError(where + str(exc)[len("profile"):]) from None

    @staticmethod
    def describe_fields() -> list[tuple[str, str, str]]:
        """(name, unit, meaning) of every field, in order.

        Returns
        -------
        list of tuple of str
            ``(name, unit, meaning)``; unit ``''`` for dimensionless fields.
        """
        return [(f.name, f.metadata["unit"], f.metadata["doc"]) for f in fields(Profile)]


Profile.__doc__ = (Profile.__doc__ or "") + "\n    Attributes\n    ----------\n" + "".join(
    f"    {f.name} : {f.metadata['unit'] or '-'}\n        {f.metadata['doc']}.\n"
    for f in fields(Profile))


def _bad(where: str, key: str, msg: str) -> InputError:
    return InputError(f"{where}.{key}: {msg}")


def _validate(p: Profile, where: str) -> None:
    """Refuse a profile that cannot fly, naming the first bad field."""
    for f in fields(p):
        v, md = getattr(p, f.name), f.metadata
        if md["kind"] == "range":
            lo, hi = v
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise _bad(where, f.name, f"must be finite, got [{lo:g}, {hi:g}]")
            if lo > hi:
                raise _bad(where, f.name, f"lo must be <= hi, got [{lo:g}, {hi:g}]")
            if md["positive"] and lo <= 0.0:
                raise _bad(where, f.name, f"must be > 0, got [{lo:g}, {hi:g}]")
            if lo < md["lower"] or hi > md["upper"]:
                raise _bad(where, f.name, f"must lie within [{md['lower']:g}, "
                                          f"{md['upper']:g}] {md['unit']}, got "
                                          f"[{lo:g}, {hi:g}]".replace("  ", " "))
        elif md["kind"] == "scalar":
            if not math.isfinite(v) or (md["positive"] and v <= 0.0):
                raise _bad(where, f.name, f"must be a finite number > 0, got {v:g}")
        elif md["kind"] == "mix":
            if len(v) != len(MANOEUVRES) or any(not math.isfinite(x) or x < 0.0 for x in v):
                raise _bad(where, f.name, "weights must be finite and >= 0")
            if sum(v) <= 0.0:
                raise _bad(where, f.name, "at least one weight must be > 0")
    if p.bank_deg[1] >= 85.0:
        raise _bad(where, "bank_deg", f"hi must be < 85 deg, got {p.bank_deg[1]:g}")
    if any(x != int(x) for x in p.s_turn_reversals):
        raise _bad(where, "s_turn_reversals", "must be integers")
    a_lo, a_hi = p.altitude_band_m
    d_lo, d_hi = p.direction_band_m
    if not a_lo <= d_lo <= d_hi <= a_hi:
        raise _bad(where, "direction_band_m", f"must lie inside altitude_band_m "
                                              f"[{a_lo:g}, {a_hi:g}], got [{d_lo:g}, {d_hi:g}]")


def _read_value(f: Any, value: Any, current: Any, where: str) -> Any:
    """A user value for field ``f`` in the field's Python form."""
    kind = f.metadata["kind"]
    if kind == "bool":
        if not isinstance(value, bool):
            raise InputError(f"{where}: must be true or false, got {value!r}")
        return value
    if kind == "mix":
        if not isinstance(value, Mapping):
            raise InputError(f"{where}: must be a table {{{', '.join(MANOEUVRES)}}} of "
                             f"weights, got {value!r}")
        w = dict(zip(MANOEUVRES, current, strict=True))
        for k, x in value.items():
            if k not in w:
                raise InputError(f"{where}.{k}: unknown manoeuvre (allowed: "
                                 f"{', '.join(MANOEUVRES)})")
            w[k] = _number(x, f"{where}.{k}")
        return tuple(w[k] for k in MANOEUVRES)
    if kind == "scalar":
        return _number(value, where)
    if isinstance(value, list | tuple):
        if len(value) != 2:
            raise InputError(f"{where}: must be [lo, hi] ({f.metadata['unit'] or 'no unit'}), "
                             f"got {len(value)} values")
        return (_number(value[0], where), _number(value[1], where))
    x = _number(value, where)
    return (x, x)


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise InputError(f"{where}: must be a number, got {x!r}")
    if not math.isfinite(float(x)):
        raise InputError(f"{where}: must be finite, got {x!r}")
    return float(x)


def _named(name: str, where: str) -> Profile:
    if name not in PROFILES:
        import difflib

        close = difflib.get_close_matches(name, list(PROFILES), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(f"{where}: unknown profile {name!r}{hint} (known: "
                         f"{', '.join(PROFILES)})")
    return PROFILES[name]


def resolve_profile(profile: Profile | str | Mapping[str, Any] | None,
                    where: str = "profile") -> Profile:
    """A :class:`Profile` from a profile, a name, an override table or None.

    Parameters
    ----------
    profile
        A :class:`Profile` (returned as is), a name of :data:`PROFILES`, an override table
        (:meth:`Profile.from_dict`, optionally with ``base``) or None (``default``).
    where
        Prefix of error messages.

    Returns
    -------
    Profile
        The resolved profile; an unknown name or bad table raises a one-line InputError.
    """
    if profile is None:
        return PROFILES["default"]
    if isinstance(profile, Profile):
        return profile
    if isinstance(profile, str):
        return _named(profile, where)
    return Profile.from_dict(profile, where=where)


def profile_names() -> tuple[str, ...]:
    """Names of the built-in profiles.

    Returns
    -------
    tuple of str
        The keys of :data:`PROFILES`, ``"default"`` first.
    """
    return tuple(PROFILES)


#: Built-in mission profiles (module docstring).
PROFILES: dict[str, Profile] = {
    "default": Profile(),
    "airliner": Profile(
        align_s=(60.0, 180.0), takeoff_run_s=(30.0, 45.0), rotation_speed_mps=(70.0, 85.0),
        climb_fpa_deg=(4.0, 7.0), climb_speed_mps=(180.0, 220.0), climb_accel_s=(100.0, 160.0),
        initial_climb_m=(10300.0, 11500.0), cruise_speed_mps=(200.0, 250.0),
        speed_accel_mps2=(0.2, 0.6), altitude_band_m=(10000.0, 12000.0),
        direction_band_m=(10500.0, 11500.0), lat_deg=(-70.0, 70.0),
        field_elevation_m=(0.0, 1000.0), bank_deg=(15.0, 25.0), roll_rate_dps=(2.0, 4.0),
        turn_deg=(10.0, 90.0), turn_max_s=240.0, s_turn_deg=(10.0, 30.0), s_turn_max_s=90.0,
        s_turn_reversals=(1, 2), vertical_climb_fpa_deg=(1.5, 3.0),
        vertical_descent_fpa_deg=(1.5, 3.0), height_change_m=(300.0, 1200.0),
        fpa_ramp_s=(10.0, 20.0), mix=(0.25, 0.02, 0.08, 0.02, 0.08, 0.55), gap_s=(30.0, 120.0),
        straight_s=(300.0, 1200.0), strict_band=True),
    "regional_turboprop": Profile(
        takeoff_run_s=(25.0, 35.0), rotation_speed_mps=(50.0, 60.0), climb_fpa_deg=(4.0, 7.0),
        climb_speed_mps=(100.0, 120.0), climb_accel_s=(40.0, 80.0),
        initial_climb_m=(3500.0, 5500.0), cruise_speed_mps=(110.0, 160.0),
        speed_accel_mps2=(0.3, 0.8), altitude_band_m=(3000.0, 7000.0),
        direction_band_m=(3500.0, 6500.0), lat_deg=(-70.0, 70.0), bank_deg=(15.0, 30.0),
        roll_rate_dps=(3.0, 6.0), turn_deg=(30.0, 180.0), turn_max_s=180.0,
        s_turn_deg=(20.0, 60.0), s_turn_max_s=60.0, s_turn_reversals=(1, 3),
        vertical_climb_fpa_deg=(2.0, 5.0), vertical_descent_fpa_deg=(2.0, 4.0),
        height_change_m=(300.0, 1500.0), fpa_ramp_s=(8.0, 15.0),
        mix=(0.25, 0.05, 0.30, 0.15, 0.10, 0.15), gap_s=(10.0, 60.0),
        straight_s=(60.0, 400.0), strict_band=True),
    "low_level_survey": Profile(
        takeoff_run_s=(20.0, 30.0), rotation_speed_mps=(35.0, 45.0), climb_fpa_deg=(4.0, 7.0),
        climb_speed_mps=(55.0, 65.0), climb_accel_s=(20.0, 40.0),
        initial_climb_m=(500.0, 1200.0), cruise_speed_mps=(60.0, 90.0),
        speed_accel_mps2=(0.3, 1.0), altitude_band_m=(300.0, 1500.0),
        direction_band_m=(450.0, 1350.0), lat_deg=(-60.0, 70.0),
        field_elevation_m=(0.0, 1000.0), bank_deg=(20.0, 45.0), roll_rate_dps=(5.0, 10.0),
        turn_deg=(180.0, 180.0), turn_max_s=240.0, s_turn_deg=(20.0, 45.0), s_turn_max_s=60.0,
        s_turn_reversals=(1, 2), vertical_climb_fpa_deg=(2.0, 5.0),
        vertical_descent_fpa_deg=(2.0, 5.0), height_change_m=(100.0, 500.0),
        fpa_ramp_s=(8.0, 12.0), mix=(0.45, 0.02, 0.05, 0.0, 0.03, 0.45), gap_s=(5.0, 15.0),
        straight_s=(120.0, 600.0), strict_band=True),
}

#: One line per built-in profile (``tolsynth generate --list-profiles``).
DESCRIPTIONS: dict[str, str] = {
    "default": "general manoeuvring aircraft, 60-250 m/s, 0.6-11 km, banks 15-60 deg, "
               "all manoeuvres often (the original generator)",
    "airliner": "jet transport: cruise 10-12 km above the field at 200-250 m/s, gentle "
                "15-25 deg turns, long straight legs",
    "regional_turboprop": "turboprop: 3-7 km, 110-160 m/s, turns up to 30 deg, frequent "
                          "climbs and descents",
    "low_level_survey": "survey aircraft: 300-1500 m above the field, 60-90 m/s, straight "
                        "lines joined by 180 deg turns at 20-45 deg bank",
}
