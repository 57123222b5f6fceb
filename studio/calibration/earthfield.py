"""The earth's field where the board is: a number the user gives, or the World Magnetic Model at a place and date.

A magnetic calibration's fitted radius B is the local field strength (times the cube root of the soft-iron
determinant, ≈1). Knowing what B should be tells a good calibration from one that only fits a patch of the
sphere well: a fit on a quarter of the sphere can have a 2 % fit error and a B 25 % too small.

`expected_field(lat_deg, lon_deg, alt_km, when)` evaluates the World Magnetic Model (WMM, NOAA NCEI and the
British Geological Survey, degree 12) with the `pygeomag` package, a pure-Python port of NOAA's reference
code that ships the coefficient files (WMM2025 for 2025.0–2030.0, earlier ones for earlier dates). Its
results match NOAA's published WMM2025 test values (tests/test_magcal_ready.py).

Conventions: latitude and longitude are geodetic (WGS 84) degrees, north and east positive; the altitude is
in km above the WGS 84 ellipsoid (mean sea level is within 0.1 km of it for this purpose); the inclination
is the dip below the horizontal (positive in the northern hemisphere); the declination is east of true north.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import date, datetime, timezone
from functools import lru_cache

MIN_FIELD_UT = 15.0
"""The weakest field the studio accepts as an expected field, µT (the earth's is 22–67 µT everywhere)."""
MAX_FIELD_UT = 80.0
"""The strongest field the studio accepts as an expected field, µT."""
MIN_ALT_KM = -1.0
MAX_ALT_KM = 850.0
"""The altitudes the WMM is defined for, km above the WGS 84 ellipsoid."""

USER_SOURCE = "given by the user"


@dataclass(frozen=True, slots=True)
class ExpectedField:
    """What the earth's field should be where the board is calibrated."""

    field_ut: float
    """Total intensity, µT."""
    inclination_deg: float | None = None
    """Dip below the horizontal, degrees (positive north of the magnetic equator); None when not known."""
    declination_deg: float | None = None
    """Angle of magnetic north east of true north, degrees; None when not known."""
    source: str = USER_SOURCE
    """Where the numbers come from, in words for people (e.g. "the World Magnetic Model (WMM-2025) at ...")."""

    def to_json(self) -> dict:
        return {"field_ut": self.field_ut, "inclination_deg": self.inclination_deg,
                "declination_deg": self.declination_deg, "source": self.source}


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"the {name} must be a number, not {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"the {name} must be a finite number, not {value!r}")
    return v


def field_from_number(field_ut) -> ExpectedField:
    """An ExpectedField from a field strength the user typed; ValueError unless 15–80 µT."""
    b = _finite("expected field", field_ut)
    if not MIN_FIELD_UT <= b <= MAX_FIELD_UT:
        raise ValueError(f"an expected field of {b:g} µT is not the earth's: give a value between "
                         f"{MIN_FIELD_UT:g} and {MAX_FIELD_UT:g} µT (it is 22–67 µT everywhere on earth)")
    return ExpectedField(field_ut=b, source=USER_SOURCE)


def as_expected_field(value: "ExpectedField | float | int | None") -> ExpectedField | None:
    """None, an ExpectedField (kept as it is) or a number of µT (checked by `field_from_number`)."""
    if value is None or isinstance(value, ExpectedField):
        return value
    if isinstance(value, bool):
        raise ValueError("the expected field must be a number of µT")
    return field_from_number(value)


EPOCHS = {2010: "wmm/WMM_2010.COF", 2015: "wmm/WMM_2015v2.COF", 2020: "wmm/WMM_2020.COF", 2025: "wmm/WMM_2025.COF"}
"""pygeomag's coefficient file for each five-year WMM epoch."""


@lru_cache(maxsize=len(EPOCHS))
def _model(epoch: int):
    from pygeomag import GeoMag

    return GeoMag(coefficients_file=EPOCHS[epoch])


def _decimal_year(when: date | datetime) -> float:
    """2025-07-02 → 2025.4986; a datetime counts its time of day too (2027-07-02 12:00 → 2027.5)."""
    if isinstance(when, datetime):
        if when.tzinfo is not None:
            when = when.astimezone(timezone.utc).replace(tzinfo=None)
        start = datetime(when.year, 1, 1)
        return when.year + (when - start) / (datetime(when.year + 1, 1, 1) - start)
    start = date(when.year, 1, 1)
    return when.year + (when - start).days / (date(when.year + 1, 1, 1) - start).days


def expected_field(lat_deg: float, lon_deg: float, alt_km: float = 0.0,
                   when: date | datetime | None = None) -> ExpectedField:
    """The WMM's total intensity (µT), inclination and declination (degrees) at a place and date.

    lat_deg: geodetic latitude, −90…90 (north positive). lon_deg: −180…180 (east positive).
    alt_km: height above the WGS 84 ellipsoid, −1…850 km (default 0). when: the date, or a datetime (its
    time of day counts; naive means UTC), default today (UTC).
    Dates from 2010 to 2030 use the model of their five-year epoch; a later date extrapolates WMM2025 past
    its end, and `source` says so. ValueError, with a plain message, for anything out of range.
    """
    lat = _finite("latitude", lat_deg)
    lon = _finite("longitude", lon_deg)
    alt = _finite("altitude", alt_km)
    if abs(lat) > 90.0:
        raise ValueError(f"latitude {lat:g}° is not on earth: use −90 to 90 (north positive)")
    if abs(lon) > 180.0:
        raise ValueError(f"longitude {lon:g}° is out of range: use −180 to 180 (east positive)")
    if not MIN_ALT_KM <= alt <= MAX_ALT_KM:
        raise ValueError(f"altitude {alt:g} km is outside the {MIN_ALT_KM:g} to {MAX_ALT_KM:g} km the World "
                         "Magnetic Model covers (give kilometres, not metres)")
    if when is None:
        when = datetime.now(timezone.utc).date()
    if not isinstance(when, date):
        raise ValueError(f"the date must be a date, not {when!r}")
    year = _decimal_year(when)
    if year < min(EPOCHS):
        raise ValueError(f"the World Magnetic Model shipped with the studio starts in {min(EPOCHS)}, not {when.year}")
    model = _model(max(e for e in EPOCHS if e <= year))
    late = year >= model.life_span[1]
    result = model.calculate(glat=lat, glon=lon, alt=alt, time=year, allow_date_outside_lifespan=late)
    source = (f"the World Magnetic Model ({model.model}) at {lat:.4g}°, {lon:.4g}°, {alt:g} km "
              f"on {when.strftime('%Y-%m-%d')}"
              + (f", extrapolated past the model's end in {model.life_span[1]:.0f}" if late else ""))
    return ExpectedField(field_ut=float(result.f) / 1000.0, inclination_deg=float(result.i),
                         declination_deg=float(result.d), source=source)


def expected_field_from_args(args) -> ExpectedField | None:
    """The `mag_expected` command's arguments as an ExpectedField, or None to clear it.

    {"field_ut": 48.5} gives the strength (15–80 µT). {"lat_deg": 47.6, "lon_deg": -122.3, "alt_km": 0.1}
    looks it up in the World Magnetic Model (alt_km defaults to 0; an optional "date" is "YYYY-MM-DD",
    default today). {} or {"field_ut": None} clears it. ValueError with a plain message for anything else.
    """
    args = dict(args or {})
    has_place = "lat_deg" in args or "lon_deg" in args
    if "field_ut" in args and has_place:
        raise ValueError("give either the field strength (field_ut) or a location (lat_deg, lon_deg), not both")
    if has_place:
        if "lat_deg" not in args or "lon_deg" not in args:
            raise ValueError("a location needs both the latitude (lat_deg) and the longitude (lon_deg)")
        when = args.get("date")
        if when is not None and not isinstance(when, date):
            try:
                when = date.fromisoformat(str(when))
            except ValueError:
                raise ValueError(f"the date {when!r} is not a date: write it as YYYY-MM-DD") from None
        alt = args.get("alt_km")
        return expected_field(args["lat_deg"], args["lon_deg"], 0.0 if alt is None else alt, when)
    return as_expected_field(args.get("field_ut"))
