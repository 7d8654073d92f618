"""Scanning strategies: functions from mission time to spin-axis direction (docs/science.md §2.2).

A strategy is a small object with a ``spin_axis(t_days)`` method returning unit vectors in
ECLIPTIC cartesian coordinates (x towards ecliptic longitude 0, z towards the north ecliptic
pole), one per time.  The spin axis is repointed once per ring (hourly for Planck); within a
ring it is fixed, so ring ``k`` uses ``spin_axis(ring_times_days(...)[k])``.

Built-in strategies (presets in ``planner/presets/strategies/*.toml``):

- :class:`Ecliptic`: the spin axis stays in the ecliptic and follows the anti-Sun direction,
  ``lambda(t) = start_lon_deg + rate_deg_per_day * t`` (uniform 360/365.25 deg/day; the
  Earth's orbital eccentricity, a +-3.4 % modulation of the rate, is ignored).
- :class:`Sinusoidal`: ``lambda_z = lambda(t)`` as above and
  ``beta_z = A sin(n lambda_z + phi)``; ``A <= 10 deg`` (solar-panel constraint) unless
  ``force=True``.  With ``A = 0`` it is the ecliptic strategy, bit for bit.
- :class:`PythonStrategy`: an adapter around any user object that implements
  ``spin_axis(t_days) -> (N, 3)`` unit vectors.

Mission start: ``start_lon_deg`` is the anti-Sun ecliptic longitude at ``t = 0``; with a
start date (anything :class:`astropy.time.Time` reads) :func:`anti_sun_lon_deg` gives the
longitude and :meth:`ScanningStrategy.at_start` returns the strategy started then.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import json
import math
import tomllib
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from catalog.errors import InputError
from catalog.quantities import value_in

#: Mean rate of the anti-Sun direction along the ecliptic (deg/day).
ANTI_SUN_RATE_DEG_PER_DAY = 360.0 / 365.25
#: Default mission length (days): one year, two sky coverages.
MISSION_DAYS = 365.25
#: Hours per ring (one spin-axis repointing per hour).
RING_HOURS = 1.0
#: Solar-panel constraint on the sinusoidal amplitude (deg).
MAX_AMPLITUDE_DEG = 10.0

PRESET_DIR = Path(__file__).resolve().parent / "presets" / "strategies"


def ring_times_days(mission_days: float = MISSION_DAYS, ring_hours: float = RING_HOURS):
    """Start times (days since mission start) of the rings of a mission.

    Ring ``k`` starts at ``k * ring_hours / 24``; a mission of ``mission_days`` holds
    ``floor(mission_days * 24 / ring_hours)`` complete rings (8766 for a 365.25-day year of
    hourly rings).

    Parameters
    ----------
    mission_days : float
        Mission length (days, or an astropy Quantity of any time unit).
    ring_hours : float
        Hours per ring (or a Quantity of any time unit).

    Examples
    --------
    >>> t = ring_times_days(1.0)
    >>> len(t), float(t[1])
    (24, 0.041666666666666664)
    """
    mission_days = float(value_in(mission_days, "day", "mission_days"))
    ring_hours = float(value_in(ring_hours, "hour", "ring_hours"))
    if not np.isfinite(mission_days) or mission_days <= 0:
        raise InputError(f"mission_days: got {mission_days}; expected a positive number of days")
    if not np.isfinite(ring_hours) or ring_hours <= 0:
        raise InputError(f"ring_hours: got {ring_hours}; expected a positive number of hours")
    n = int(np.floor(mission_days * 24.0 / ring_hours + 1e-9))
    if n < 2:
        raise InputError(
            f"mission_days: {mission_days} d holds fewer than two {ring_hours} h rings; "
            "expected a longer mission"
        )
    return np.arange(n, dtype=np.float64) * (ring_hours / 24.0)


def lonlat_to_vec(lon_rad, lat_rad):
    """Unit vectors (..., 3) from longitude and latitude in radians (or angle Quantities)."""
    lon_rad = np.asarray(value_in(lon_rad, "rad", "lon_rad"), dtype=np.float64)
    lat_rad = np.asarray(value_in(lat_rad, "rad", "lat_rad"), dtype=np.float64)
    cl = np.cos(lat_rad)
    return np.stack([cl * np.cos(lon_rad), cl * np.sin(lon_rad), np.sin(lat_rad)], axis=-1)


def anti_sun_lon_deg(date) -> float:
    """Ecliptic longitude (deg, true ecliptic, equinox J2000) of the anti-Sun direction.

    Parameters
    ----------
    date : str or astropy.time.Time
        Anything :class:`astropy.time.Time` accepts, e.g. ``"2009-08-13"``.

    Examples
    --------
    >>> lon = anti_sun_lon_deg("2009-09-22T12:00")  # Sun near the autumn equinox
    >>> bool(min(lon, 360 - lon) < 1)
    True
    """
    import warnings

    from astropy.coordinates import GeocentricTrueEcliptic, get_body
    from astropy.time import Time

    try:
        with warnings.catch_warnings():
            # a far-future date: ERFA's "dubious year" (leap seconds unknown), harmless here
            warnings.simplefilter("ignore")
            t = date if isinstance(date, Time) else Time(date)
    except (ValueError, TypeError):
        # astropy's message lists every format it tried, over many lines: one line here
        raise InputError(
            f"--start / start: cannot read {date!r} as a date; expected an ISO date such as "
            "2009-08-13 or 2009-08-13T00:00:00 (anything astropy.time.Time reads)"
        ) from None
    with warnings.catch_warnings():
        # Far-future dates warn about leap seconds/IERS; the longitude is still fine to 1".
        warnings.simplefilter("ignore")
        sun = get_body("sun", t).transform_to(GeocentricTrueEcliptic(equinox="J2000"))
    return float((sun.lon.deg + 180.0) % 360.0)


class ScanningStrategy:
    """Base class: a function from mission time to spin-axis unit vectors.

    Subclasses set ``name`` and ``PARAMS`` (parameter name -> default) and implement
    :meth:`spin_axis`.  ``params`` holds the values in use (JSON-friendly).
    """

    name: ClassVar[str] = "strategy"
    description: ClassVar[str] = ""
    PARAMS: ClassVar[dict[str, Any]] = {}
    ring_hours: float = RING_HOURS

    def __init__(self, **params):
        self.params = {**self.PARAMS, **params}

    def spin_axis(self, t_days) -> np.ndarray:  # pragma: no cover - abstract
        """Spin-axis unit vectors ``(N, 3)``, ecliptic cartesian, at times ``t_days``.

        ``t_days`` is in days since mission start, or an astropy Quantity of any time unit
        (the built-in strategies convert it).
        """
        raise NotImplementedError

    # -- helpers shared by all strategies -------------------------------------------------
    def ring_times_days(self, mission_days: float = MISSION_DAYS) -> np.ndarray:
        """Ring start times of this strategy (its own ``ring_hours``)."""
        return ring_times_days(mission_days, self.ring_hours)

    def ring_axes(self, mission_days: float = MISSION_DAYS) -> np.ndarray:
        """Spin axes of every ring of the mission, ``(K, 3)``, checked to be unit vectors."""
        t = self.ring_times_days(mission_days)
        z = np.asarray(self.spin_axis(t), dtype=np.float64)
        if z.shape != (len(t), 3):
            raise InputError(
                f"strategy {self.name!r}: spin_axis(t) returned shape {z.shape} for "
                f"{len(t)} times; expected ({len(t)}, 3) unit vectors"
            )
        norm = np.linalg.norm(z, axis=1)
        if not np.all(np.isfinite(norm)) or np.max(np.abs(norm - 1.0)) > 1e-6:
            raise InputError(
                f"strategy {self.name!r}: spin_axis(t) returned vectors that are not unit "
                "length (or not finite); expected unit vectors in ecliptic cartesian coordinates"
            )
        return z

    def widest_step_arcmin(self, mission_days: float = MISSION_DAYS) -> float:
        """The largest angle between the spin axes of consecutive rings (arcmin).

        A passage's cross-scan gap is this step times ``|cos psi|`` at most, so a strategy
        whose widest step stays within the usability model's widest simulated gap has no
        passage beyond it.

        Examples
        --------
        >>> round(Ecliptic(ring_hours=1.0).widest_step_arcmin(30), 3)  # 0.9856 deg/day
        2.464
        """
        z = self.ring_axes(mission_days)
        if len(z) < 2:
            return 0.0
        # the chord is exact where arccos of the dot product loses digits (steps ~1e-3 rad)
        chord = np.linalg.norm(np.diff(z, axis=0), axis=1).max()
        return float(np.degrees(2.0 * np.arcsin(min(chord / 2.0, 1.0))) * 60.0)

    def at_start(self, start) -> ScanningStrategy:
        """This strategy started at date ``start`` (sets ``start_lon_deg``; None = as is)."""
        if start is None:
            return self
        if "start_lon_deg" not in self.params:
            raise InputError(
                f"strategy {self.name!r} has no start_lon_deg parameter, so a start date "
                "cannot be applied; expected a strategy with start_lon_deg or no --start"
            )
        params = {**self.params, "start_lon_deg": anti_sun_lon_deg(start)}
        return self.with_params(**params)

    def with_params(self, **params) -> ScanningStrategy:
        """A copy with some parameters changed (keeping a user-given name)."""
        out = type(self)(**{**self.params, **params})
        if "name" in self.__dict__:
            out.name = self.name
        return out

    def to_dict(self) -> dict:
        """JSON-friendly description: ``{"name": ..., "params": {...}}``.

        A built-in class under a user's name (a strategy TOML with ``name = "wobble"``,
        ``class = "sinusoidal"``) also gets ``"class": "sinusoidal"``.
        """
        out = {"name": self.name, "params": {k: _plain(v) for k, v in self.params.items()}}
        if type(self) in BUILTIN_CLASSES.values() and self.name != type(self).name:
            out["class"] = type(self).name
        return out

    def label(self) -> str:
        """Short human label, e.g. ``sinusoidal(A=5, n=2, phi=30)``."""
        inner = ", ".join(f"{k}={_plain(v)}" for k, v in self.params.items())
        return f"{self.name}({inner})"

    def hash(self) -> str:
        """16 hex characters identifying the strategy and its parameters."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def __repr__(self) -> str:
        return self.label()


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


#: Shortest ring (h): one spin of the satellite (1 rpm); a shorter ring is not a ring.
MIN_RING_HOURS = 1.0 / 60.0
#: Known top-level keys of a strategy TOML file.
TOML_KEYS = ("name", "class", "python", "description", "params")


def _number(name: str, value, strategy: str, unit: str | None = None) -> float:
    if unit is not None:
        # a Quantity of a compatible unit is converted to the unit of the parameter's name
        value = value_in(value, unit, f"strategy {strategy!r}: parameter {name}")
    if isinstance(value, bool | np.bool_):
        raise InputError(
            f"strategy {strategy!r}: parameter {name}={str(value).lower()} is a boolean; "
            "expected a number"
        )
    if isinstance(value, str | bytes):
        # text is refused even when it reads as a number (TOML "7.5" is a string)
        raise InputError(
            f"strategy {strategy!r}: parameter {name}={value!r} is text; expected a number "
            "(in a TOML file: without quotes)"
        )
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(
            f"strategy {strategy!r}: parameter {name}={value!r} is not a number; expected a number"
        ) from None
    if not np.isfinite(x):
        raise InputError(
            f"strategy {strategy!r}: parameter {name}={value!r}; expected a finite number"
        )
    return x


class Ecliptic(ScanningStrategy):
    """Ecliptic baseline: spin axis in the ecliptic, following the anti-Sun direction.

    Parameters
    ----------
    start_lon_deg : float
        Anti-Sun ecliptic longitude at mission start.
    rate_deg_per_day : float
        Drift rate of the spin axis in longitude (default 360/365.25).
    ring_hours : float
        Hours per ring (spin-axis repointing period).

    Each may also be an astropy Quantity of a compatible unit (converted to the unit of its
    name; ``rate_deg_per_day`` to deg/day).

    Examples
    --------
    >>> z = Ecliptic().spin_axis([0.0, 365.25 / 4])
    >>> np.round(z, 6).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    """

    name = "ecliptic"
    description = "spin axis in the ecliptic, following the anti-Sun direction (~1 deg/day)"
    PARAMS = {
        "start_lon_deg": 0.0,
        "rate_deg_per_day": ANTI_SUN_RATE_DEG_PER_DAY,
        "ring_hours": RING_HOURS,
    }

    def __init__(
        self,
        start_lon_deg: float = 0.0,
        rate_deg_per_day: float = ANTI_SUN_RATE_DEG_PER_DAY,
        ring_hours: float = RING_HOURS,
    ):
        start_lon_deg = _number("start_lon_deg", start_lon_deg, self.name, "deg")
        rate_deg_per_day = _number("rate_deg_per_day", rate_deg_per_day, self.name, "deg/day")
        ring_hours = _number("ring_hours", ring_hours, self.name, "hour")
        if ring_hours < MIN_RING_HOURS:
            raise InputError(
                f"strategy {self.name!r}: ring_hours={ring_hours:g}; expected >= "
                f"{MIN_RING_HOURS:.4g} h (one spin of the satellite at 1 rpm)"
            )
        if not 0 < abs(rate_deg_per_day) <= 360.0:
            # zero never scans the sky; negative is a retrograde drift (a valid study case)
            raise InputError(
                f"strategy {self.name!r}: rate_deg_per_day={rate_deg_per_day:g}; expected a "
                "non-zero drift rate of at most 360 deg/day in size (the anti-Sun rate is "
                "~0.9856)"
            )
        if abs(abs(rate_deg_per_day) - math.radians(ANTI_SUN_RATE_DEG_PER_DAY)) < 3e-4:
            raise InputError(
                f"strategy {self.name!r}: rate_deg_per_day={rate_deg_per_day:g} is the anti-Sun "
                f"rate in radians per day; expected degrees per day "
                f"({ANTI_SUN_RATE_DEG_PER_DAY:.4f}; a drift this slow, meant in deg/day, can "
                "be written as a Python strategy)"
            )
        super().__init__(
            start_lon_deg=start_lon_deg, rate_deg_per_day=rate_deg_per_day, ring_hours=ring_hours
        )
        self.ring_hours = ring_hours

    def _lon_rad(self, t_days) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_days, dtype=np.float64))
        return np.deg2rad(self.params["start_lon_deg"] + self.params["rate_deg_per_day"] * t)

    def _lat_rad(self, lon_rad) -> np.ndarray:
        return np.zeros_like(lon_rad)

    def spin_axis(self, t_days) -> np.ndarray:
        """Spin-axis unit vectors ``(N, 3)`` (ecliptic cartesian) at ``t_days``.

        Parameters
        ----------
        t_days : float or array_like
            Times since mission start (days, or an astropy Quantity of any time unit).
        """
        lon = self._lon_rad(value_in(t_days, "day", "t_days"))
        return lonlat_to_vec(lon, self._lat_rad(lon))

    def ring_axes(self, mission_days: float = MISSION_DAYS) -> np.ndarray:
        """Spin axes of every ring of the mission, ``(K, 3)`` (unit by construction).

        The same floats as ``spin_axis(ring_times_days(mission_days))``; the longitude's
        cosine and sine are shared by every strategy with the same drift (a sweep varies
        the latitude only), so they are computed once.
        """
        cls = type(self)
        if cls.spin_axis is not Ecliptic.spin_axis or cls._lon_rad is not Ecliptic._lon_rad:
            return super().ring_axes(mission_days)  # a subclass with its own trajectory
        p = self.params
        lon, cos_lon, sin_lon = _longitude_terms(
            float(p["start_lon_deg"]),
            float(p["rate_deg_per_day"]),
            self.ring_hours,
            float(value_in(mission_days, "day", "mission_days")),
        )
        lat = self._lat_rad(lon)
        cl = np.cos(lat)
        return np.stack([cl * cos_lon, cl * sin_lon, np.sin(lat)], axis=-1)


@functools.lru_cache(maxsize=8)
def _longitude_terms(start_lon_deg, rate_deg_per_day, ring_hours, mission_days):
    """``(lon, cos lon, sin lon)`` of the rings of an ecliptic drift (read-only, cached)."""
    t = ring_times_days(mission_days, ring_hours)
    lon = np.deg2rad(start_lon_deg + rate_deg_per_day * t)
    out = (lon, np.cos(lon), np.sin(lon))
    for a in out:
        a.flags.writeable = False
    return out


class Sinusoidal(Ecliptic):
    """Sinusoidal strategy: ``lambda_z = lambda``, ``beta_z = A sin(n lambda_z + phi)``.

    Parameters
    ----------
    amplitude_deg : float
        ``A``; must be <= 10 deg (solar-panel constraint) unless ``force=True``.
    periods : float
        ``n``, oscillations per revolution of the anti-Sun longitude (per year).
    phase_deg : float
        ``phi``.  (The Earth-aspect constraint, <= 15 deg, limits the useful ``phi``;
        not enforced here.)
    force : bool
        Allow ``A > 10 deg`` for studies.
    start_lon_deg, rate_deg_per_day, ring_hours
        As :class:`Ecliptic`. ``amplitude_deg`` and ``phase_deg`` may also be angle
        Quantities.

    Examples
    --------
    >>> z = Sinusoidal(amplitude_deg=10, periods=1, phase_deg=90).spin_axis([0.0])
    >>> round(float(np.degrees(np.arcsin(z[0, 2]))), 6)
    10.0
    """

    name = "sinusoidal"
    description = "lambda_z = lambda, beta_z = A sin(n lambda + phi); A <= 10 deg (solar panels)"
    PARAMS = {
        "amplitude_deg": 0.0,
        "periods": 1.0,
        "phase_deg": 0.0,
        "force": False,
        **Ecliptic.PARAMS,
    }

    def __init__(
        self,
        amplitude_deg: float = 0.0,
        periods: float = 1.0,
        phase_deg: float = 0.0,
        force: bool = False,
        start_lon_deg: float = 0.0,
        rate_deg_per_day: float = ANTI_SUN_RATE_DEG_PER_DAY,
        ring_hours: float = RING_HOURS,
    ):
        super().__init__(start_lon_deg, rate_deg_per_day, ring_hours)
        a = _number("amplitude_deg", amplitude_deg, self.name, "deg")
        n = _number("periods", periods, self.name)
        phi = _number("phase_deg", phase_deg, self.name, "deg")
        if not isinstance(force, bool | np.bool_):
            raise InputError(
                f"strategy {self.name!r}: force={force!r}; expected true or false (a boolean; "
                "in a TOML file: without quotes)"
            )
        if not n >= 1:
            raise InputError(
                f"strategy {self.name!r}: periods={n:g}; expected >= 1 oscillation per year"
            )
        if a < 0:
            raise InputError(f"strategy {self.name!r}: amplitude_deg={a}; expected >= 0")
        if abs(a) > 90:
            raise InputError(f"strategy {self.name!r}: amplitude_deg={a}; expected <= 90")
        if a > MAX_AMPLITUDE_DEG and not force:
            raise InputError(
                f"strategy {self.name!r}: amplitude_deg={a} exceeds {MAX_AMPLITUDE_DEG:g} deg, "
                "the solar-panel constraint (the Sun must stay within 10 deg of the spin "
                "axis, which the solar panels face); expected A <= 10 deg, or force=True (--force) "
                "for studies"
            )
        ecl = {k: self.params[k] for k in Ecliptic.PARAMS}
        self.params = {
            "amplitude_deg": a,
            "periods": n,
            "phase_deg": phi,
            "force": bool(force),
            **ecl,
        }

    def _lat_rad(self, lon_rad) -> np.ndarray:
        a = np.deg2rad(self.params["amplitude_deg"])
        n = self.params["periods"]
        phi = np.deg2rad(self.params["phase_deg"])
        return a * np.sin(n * lon_rad + phi)


class PythonStrategy(ScanningStrategy):
    """Adapter: a user object (or class) implementing ``spin_axis(t_days) -> (N, 3)``.

    Parameters
    ----------
    obj : object or class
        Instance with ``spin_axis``; a class is instantiated with ``**params``.
    name : str, optional
        Label (default: the class name).
    **params
        Passed to the class constructor; kept in ``params`` for provenance.

    Examples
    --------
    >>> class Polar:
    ...     def spin_axis(self, t):
    ...         t = np.asarray(t, float)
    ...         return np.stack([np.zeros_like(t), np.zeros_like(t), np.ones_like(t)], -1)
    >>> PythonStrategy(Polar).spin_axis([0.0, 1.0]).shape
    (2, 3)
    """

    description = "user Python class implementing spin_axis(t_days) -> (N, 3) unit vectors"

    def __init__(self, obj, name: str | None = None, *, source: dict | None = None, **params):
        defaults = {}
        if inspect.isclass(obj):
            cls = obj
            valid = _init_params(cls)
            _check_params(cls.__name__, params, valid)
            # the constructor's plain defaults are recorded too (provenance, --start)
            defaults = {
                k: v
                for k, v in (valid or {}).items()
                if isinstance(v, bool | int | float | str) and k not in params
            }
            try:
                obj = cls(**params)
            except Exception as exc:  # user code: any failure is the strategy's
                raise InputError(
                    f"strategy {cls.__name__!r}: cannot construct it ({type(exc).__name__}: {exc})"
                ) from None
        if not callable(getattr(obj, "spin_axis", None)):
            raise InputError(
                f"strategy {type(obj).__name__!r}: has no spin_axis(t_days) method; expected a "
                "class implementing spin_axis(t_days) -> (N, 3) unit vectors"
            )
        self._obj = obj
        self.name = name or type(obj).__name__
        self.params = {**defaults, **params}
        cls = type(obj)
        self.source = dict(source) if source else {"class": f"{cls.__module__}.{cls.__qualname__}"}
        rh = getattr(obj, "ring_hours", RING_HOURS)
        self.ring_hours = _number("ring_hours", rh, self.name, "hour")
        if self.ring_hours < MIN_RING_HOURS:
            raise InputError(
                f"strategy {self.name!r}: ring_hours={self.ring_hours:g}; expected >= "
                f"{MIN_RING_HOURS:.4g} h (one spin of the satellite at 1 rpm)"
            )

    def spin_axis(self, t_days) -> np.ndarray:
        """Delegate to the wrapped object's ``spin_axis`` (``t_days`` converted to days)."""
        t = np.atleast_1d(np.asarray(value_in(t_days, "day", "t_days"), float))
        try:
            z = self._obj.spin_axis(t)
            return np.asarray(z, float)
        except Exception as exc:  # user code: report which class failed, in one line
            raise InputError(
                f"strategy {self.name!r}: spin_axis(t_days) raised {type(exc).__name__}: "
                f"{exc}; expected (N, 3) unit vectors"
            ) from None

    def with_params(self, **params) -> ScanningStrategy:
        """A new instance of the wrapped class with some parameters changed (same name)."""
        return PythonStrategy(
            type(self._obj), name=self.name, source=self.source, **{**self.params, **params}
        )

    def to_dict(self) -> dict:
        """``{"name", "params", "ring_hours", "source"}``: ``source`` says where the class
        came from (``python``: the ``file.py:Class`` or ``module:Class`` given, ``file`` and
        ``sha256`` of a file), so that a run can be traced to the code that planned it."""
        return super().to_dict() | {"ring_hours": self.ring_hours, "source": dict(self.source)}


BUILTIN_CLASSES: dict[str, type[ScanningStrategy]] = {
    "ecliptic": Ecliptic,
    "sinusoidal": Sinusoidal,
}


def _init_params(cls) -> dict[str, Any] | None:
    """Parameter names -> defaults of a class constructor (None if it takes **kwargs)."""
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):
        return {}
    out = {}
    for p in list(sig.parameters.values())[1:]:
        if p.kind is p.VAR_KEYWORD:
            return None
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
            out[p.name] = None if p.default is p.empty else p.default
    return out


def _check_params(name: str, params: dict, valid: dict | None) -> None:
    if valid is None:
        return
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise InputError(
            f"strategy {name!r}: unknown parameter(s) {', '.join(unknown)}; valid parameters: "
            f"{', '.join(valid) or '(none)'}"
        )


def _preset_files() -> dict[str, Path]:
    return {p.stem: p for p in sorted(PRESET_DIR.glob("*.toml"))}


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the strategy file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: byte {exc.start + 1} is not UTF-8 text; expected a UTF-8 strategy TOML file"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc}); expected a strategy TOML file") from None
    unknown = sorted(set(data) - set(TOML_KEYS))
    if unknown:
        raise InputError(
            f"{path}: unknown key(s) {', '.join(unknown)}; expected only {', '.join(TOML_KEYS)}"
        )
    if "params" in data and not isinstance(data["params"], dict):
        raise InputError(
            f"{path}: params = {data['params']!r} is not a table; expected a [params] table "
            "of parameter = value lines"
        )
    for key in ("name", "class", "python", "description"):
        if key in data and not isinstance(data[key], str):
            raise InputError(f"{path}: {key} = {data[key]!r}; expected a string")
    return data


def _import_python(spec: str, params: dict, base: Path | None = None) -> PythonStrategy:
    """``"package.module:Class"`` or ``"path/to/file.py:Class"`` -> PythonStrategy.

    ``base``: the folder of the strategy TOML that names the file; a relative file path is
    looked up there first, then in the current folder.
    """
    mod_name, _, cls_name = spec.rpartition(":")
    if not mod_name or not cls_name:
        raise InputError(f"strategy {spec!r}: expected module:Class or file.py:Class")
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            tried = [path]
            if base is not None and not path.is_absolute():
                tried.insert(0, base / path)
            found = [t for t in tried if t.is_file()]
            if not found:
                where = " or ".join(dict.fromkeys(str(t.absolute()) for t in tried))
                raise InputError(f"strategy {spec!r}: file {path} not found (looked for {where})")
            path = found[0]
            mspec = importlib.util.spec_from_file_location(f"_pointcal_user_{path.stem}", path)
            module = importlib.util.module_from_spec(mspec)
            mspec.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
    except InputError:
        raise
    except ModuleNotFoundError as exc:
        hint = ""
        if exc.name == mod_name.split(".")[0] and not mod_name.endswith(".py"):
            hint = (
                f"; for a file give its path ({mod_name.replace('.', '/')}.py:{cls_name}), "
                "for a module put its folder on PYTHONPATH"
            )
        raise InputError(f"strategy {spec!r}: cannot import {mod_name} ({exc}){hint}") from None
    except Exception as exc:  # user code: report the failure as bad input
        raise InputError(f"strategy {spec!r}: cannot import {mod_name} ({exc})") from None
    obj = getattr(module, cls_name, None)
    if obj is None:
        raise InputError(f"strategy {spec!r}: {mod_name} has no attribute {cls_name!r}")
    source = {"python": spec}
    if not mod_name.endswith(".py") or getattr(obj, "__module__", None) != module.__name__:
        # the file that defines the class (a package's __init__ or a module that re-exports
        # it is not the code that plans), for provenance and for the sweep's resume
        try:
            path = Path(inspect.getsourcefile(obj) or "")
        except TypeError:  # (not a class or function defined in a file)
            path = Path(getattr(module, "__file__", None) or "")
    if path.suffix == ".py" and path.is_file():
        from catalog.atomic import sha256_file

        source |= {"file": str(path.absolute()), "sha256": sha256_file(path)}
    return PythonStrategy(obj, source=source, **params)


def _from_mapping(data: dict, params: dict, where: str) -> ScanningStrategy:
    """Build a strategy from a TOML mapping (``class``/``python`` + ``[params]``)."""
    file_params = dict(data.get("params", {}))
    merged = {**file_params, **params}
    if "python" in data:
        if "class" in data:
            raise InputError(
                f"{where}: both class = {data['class']!r} and python = {data['python']!r}; "
                "expected one of them"
            )
        from catalog.checks import is_number_text  # noqa: PLC0415

        preset = where.startswith(str(PRESET_DIR))
        for key, value in file_params.items():
            if isinstance(value, str) and is_number_text(value):
                # a number written as text is a typo, and user code would get the text (or
                # silently convert it); other text is the class's own (a mode name)
                raise InputError(
                    f"{where}: [params] {key} = {value!r} is text; expected a number "
                    "(without quotes)"
                )
        try:
            obj = _import_python(
                str(data["python"]), merged, None if preset else Path(where).parent
            )
        except InputError as exc:
            if where in str(exc) or preset:
                raise
            raise InputError(f"{where}: {exc}") from None
        name = str(data.get("name", "") or "") or ("" if preset else Path(where).stem)
        if name:
            # the TOML's name (else the file's) labels the outputs: two files of one class
            # with other parameters must not share reports/<Class>/
            obj.name = name
        return obj
    cls_name = str(data.get("class", "")).lower()
    if cls_name not in BUILTIN_CLASSES:
        raise InputError(
            f"{where}: class={data.get('class')!r} is not a strategy class; expected one of "
            f'{", ".join(BUILTIN_CLASSES)} (or python = "module:Class")'
        )
    cls = BUILTIN_CLASSES[cls_name]
    try:
        _check_params(str(data.get("name", cls_name)), merged, cls.PARAMS)
        obj = cls(**merged)
    except InputError as exc:
        if where in str(exc) or where.startswith(str(PRESET_DIR)):
            raise
        raise InputError(f"{where}: {exc}") from None
    name = str(data.get("name", "") or "")
    if not name and not where.startswith(str(PRESET_DIR)):
        # a user's file without a name is labelled by the file (its outputs must not land
        # in the preset's folder, reports/ecliptic, and replace the baseline's)
        name = Path(where).stem
    if name and name != cls.name:
        obj.name = name  # the user's name labels outputs; to_dict records the class
    return obj


def load_strategy(name_or_path, **params) -> ScanningStrategy:
    """A strategy from a preset name, a TOML file, or a Python ``module:Class`` path.

    Parameters
    ----------
    name_or_path : str, Path or ScanningStrategy
        ``"ecliptic"``/``"sinusoidal"`` (presets), a ``.toml`` file (``class = "sinusoidal"``
        or ``python = "module:Class"``, and a ``[params]`` table), or ``"pkg.mod:Class"`` /
        ``"file.py:Class"`` (a class implementing ``spin_axis(t_days)``).
    **params
        Parameters overriding the preset/file values; None values are ignored.

    Raises
    ------
    InputError
        Unknown strategy (listing the valid ones), unknown parameter (listing the valid
        ones), or an invalid value (e.g. A > 10 deg without force).

    Examples
    --------
    >>> load_strategy("sinusoidal", amplitude_deg=5, periods=2).params["amplitude_deg"]
    5.0
    """
    params = {k: v for k, v in params.items() if v is not None}
    if isinstance(name_or_path, ScanningStrategy):
        return name_or_path.with_params(**params) if params else name_or_path
    text = str(name_or_path)
    presets = _preset_files()
    if text in presets:
        return _from_mapping(_read_toml(presets[text]), params, str(presets[text]))
    path = Path(text)
    if text.endswith(".toml"):
        if not path.is_file():
            raise InputError(f"strategy file {path} not found; expected a strategy TOML file")
        return _from_mapping(_read_toml(path), params, str(path))
    if ":" in text:
        return _import_python(text, params)
    raise InputError(
        f"strategy {text!r} unknown; expected one of {', '.join(presets) or '(no presets)'}, "
        "a strategy .toml file, or module:Class"
    )


def list_strategies() -> list[dict]:
    """The preset strategies: name, class, description and parameters with defaults.

    Examples
    --------
    >>> sorted(s["name"] for s in list_strategies())
    ['ecliptic', 'sinusoidal']
    """
    out = []
    for name, path in _preset_files().items():
        data = _read_toml(path)
        cls = BUILTIN_CLASSES.get(str(data.get("class", "")).lower())
        params = {**(cls.PARAMS if cls else {}), **data.get("params", {})}
        out.append(
            {
                "name": name,
                "class": data.get("class", data.get("python", "")),
                "description": data.get("description", cls.description if cls else ""),
                "params": params,
                "file": str(path),
            }
        )
    return out


__all__ = [
    "ANTI_SUN_RATE_DEG_PER_DAY",
    "Ecliptic",
    "MAX_AMPLITUDE_DEG",
    "MISSION_DAYS",
    "PythonStrategy",
    "ScanningStrategy",
    "Sinusoidal",
    "anti_sun_lon_deg",
    "list_strategies",
    "load_strategy",
    "lonlat_to_vec",
    "ring_times_days",
]
