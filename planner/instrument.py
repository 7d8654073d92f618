"""Instrument model: a channel's focal plane as data (docs/science.md §2.1).

An instrument is a TOML file (presets ship in ``planner/presets/instruments/``; users may
pass their own file with the same schema)::

    name = "planck-hfi-857"
    description = "..."            # optional
    freq_ghz = 857
    boresight_deg = 85.0           # angle of the FRP line of sight from the spin axis
    step_arcmin = 2.5              # nominal hourly spin-axis repointing
    noise_jy = 0.284               # noise of one binned ring, Jy (per detector)
    pairs = [["857-1", "857-3"], ["857-2", "857-4"]]   # aligned pairs [a, b]

    [[detectors]]
    name = "857-1"
    phi_uv_deg = -59.7394          # either (phi_uv_deg, theta_uv_deg), RIMO style ...
    theta_uv_deg = 1.031869
    # u_arcmin = 31.2              # ... or (u_arcmin, v_arcmin) directly
    # v_arcmin = -53.5
    fwhm_arcmin = 4.34
    # noise_jy = 0.284             # optional per-detector override (mixed-channel rows)
    # freq_ghz = 857               # optional per-detector channel (mixed-channel rows)

Conventions (binding, docs/science.md §2.1):

* ``u`` is the cross-scan and ``v`` the in-scan offset of a detector from the FRP
  (fiducial reference point); from RIMO angles ``u = theta cos(phi)``, ``v = theta sin(phi)``.
* A roll ``rho`` of the focal plane about the FRP puts detector ``j`` at cross-scan
  ``Y_j = u_j cos(rho) - v_j sin(rho)`` (in-scan ``u_j sin(rho) + v_j cos(rho)``).
* An aligned pair ``[a, b]`` has nominal offsets ``du = u_b - u_a``, ``dv = v_b - v_a``;
  its cross-scan separation under roll is ``C_sep = Y_b - Y_a = du cos(rho) - dv sin(rho)``.
  ``NS_sep`` is the in-scan separation ``dv`` averaged over the pairs.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from catalog.errors import InputError
from catalog.quantities import value_in

ARCMIN = math.pi / (180.0 * 60.0)
#: FWHM / sigma of a Gaussian beam.
FWHM_TO_SIGMA = 1.0 / math.sqrt(8.0 * math.log(2.0))

_PRESET_DIR = Path(__file__).resolve().parent / "presets" / "instruments"
_TOP_REQUIRED = ("name", "freq_ghz", "noise_jy", "detectors", "pairs")
_TOP_OPTIONAL = ("description", "boresight_deg", "step_arcmin")
_DET_KEYS = {
    "name",
    "phi_uv_deg",
    "theta_uv_deg",
    "u_arcmin",
    "v_arcmin",
    "fwhm_arcmin",
    "noise_jy",
    "freq_ghz",
}


@dataclass(frozen=True)
class Detector:
    """One detector: offsets from the FRP (arcmin) and Gaussian beam FWHM (arcmin).

    ``noise_jy`` and ``freq_ghz`` are None unless the file overrides the instrument's.
    """

    name: str
    u_arcmin: float
    v_arcmin: float
    fwhm_arcmin: float
    noise_jy: float | None = None
    freq_ghz: float | None = None


@dataclass(frozen=True)
class Instrument:
    """A channel's focal plane: detectors, aligned pairs, noise, boresight and step.

    Build it with :meth:`Instrument.load` (preset name or TOML path) or
    :meth:`Instrument.from_mapping` (a dict with the TOML schema).

    Examples
    --------
    >>> inst = Instrument.load("planck-hfi-857")
    >>> round(inst.ns_sep_arcmin, 1)
    72.1
    >>> inst.cross_scan_rad(0.0).shape
    (4,)
    """

    name: str
    freq_ghz: float
    detectors: tuple[Detector, ...]
    pairs: tuple[tuple[int, int], ...]
    noise_jy: float
    boresight_deg: float = 85.0
    step_arcmin: float = 2.5
    description: str = ""
    source: str = field(default="", compare=False)

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, name_or_path: str | Path) -> Instrument:
        """Load a preset by name (e.g. ``"planck-hfi-857"``) or a TOML file by path.

        Raises
        ------
        InputError
            Unknown preset (the message lists the known ones), unreadable file, invalid
            TOML, a missing field or a value with the wrong unit or range.

        Examples
        --------
        >>> Instrument.load("planck-hfi-2003-nominal").detectors[0].fwhm_arcmin
        5.0
        """
        if isinstance(name_or_path, Instrument):
            return name_or_path
        text = str(name_or_path)
        path = Path(text)
        looks_like_path = path.suffix.lower() == ".toml" or "/" in text or "\\" in text
        if not looks_like_path and not path.is_file():
            presets = _preset_files()
            if text not in presets:
                raise InputError(
                    f"unknown instrument {text!r}: expected a preset name "
                    f"({', '.join(sorted(presets))}) or a path to a .toml file"
                )
            return cls._from_toml_text(presets[text].read_text(), f"preset {text}")
        if not path.is_file():
            raise InputError(f"instrument file {text}: not found (expected a TOML file)")
        try:
            content = path.read_bytes().decode("utf-8")
        except OSError as exc:
            raise InputError(f"instrument file {text}: cannot be read ({exc})") from exc
        except UnicodeDecodeError as exc:
            raise InputError(
                f"instrument file {text}: byte {exc.start + 1} is not UTF-8 text; expected a "
                "UTF-8 TOML file"
            ) from None
        return cls._from_toml_text(content, str(path))

    @classmethod
    def _from_toml_text(cls, text: str, where: str) -> Instrument:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"instrument file {where}: invalid TOML ({exc})") from exc
        return cls.from_mapping(data, source=where)

    @classmethod
    def from_mapping(cls, data: dict, *, source: str = "<mapping>") -> Instrument:
        """Build and validate an instrument from a dict with the TOML schema.

        Examples
        --------
        >>> d = {"name": "toy", "freq_ghz": 857, "noise_jy": 0.3,
        ...      "pairs": [["a", "c"], ["b", "d"]],
        ...      "detectors": [{"name": n, "u_arcmin": u, "v_arcmin": v, "fwhm_arcmin": 5}
        ...                    for n, u, v in [("a", 0, -36), ("b", 1.5, -36),
        ...                                    ("c", 0, 36), ("d", 1.5, 36)]]}
        >>> Instrument.from_mapping(d).ns_sep_arcmin
        72.0
        """
        where = f"instrument file {source}"
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a table of fields")
        unknown = set(data) - set(_TOP_REQUIRED) - set(_TOP_OPTIONAL)
        if unknown:
            raise InputError(
                f"{where}: unknown field(s) {', '.join(sorted(unknown))} (expected "
                f"{', '.join(_TOP_REQUIRED + _TOP_OPTIONAL)})"
            )
        for key in _TOP_REQUIRED:
            if key not in data:
                raise InputError(f"{where}: missing field {key!r}")
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{where}: field 'name' must be a non-empty string")
        freq = _positive(data["freq_ghz"], f"{where}: field 'freq_ghz' (GHz)")
        noise = _positive(data["noise_jy"], f"{where}: field 'noise_jy' (Jy per binned ring)")
        boresight = _number(data.get("boresight_deg", 85.0), f"{where}: field 'boresight_deg'")
        if not 0.0 < boresight < 180.0:
            raise InputError(
                f"{where}: field 'boresight_deg' = {boresight} must lie in (0, 180) degrees"
            )
        if boresight < 0.5 * math.pi:
            raise InputError(
                f"{where}: field 'boresight_deg' = {boresight} looks like radians; "
                "expected degrees (Planck: 85)"
            )
        step = _positive(data.get("step_arcmin", 2.5), f"{where}: field 'step_arcmin' (arcmin)")

        description = data.get("description", "")
        if not isinstance(description, str):
            raise InputError(f"{where}: field 'description' must be a string")

        raw_dets = data["detectors"]
        if not isinstance(raw_dets, list) or not raw_dets:
            raise InputError(f"{where}: field 'detectors' must be a non-empty [[detectors]] list")
        dets = tuple(_parse_detector(d, i, where) for i, d in enumerate(raw_dets))
        names = [d.name for d in dets]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise InputError(f"{where}: duplicate detector name(s) {', '.join(dupes)}")
        pairs = _parse_pairs(data["pairs"], names, where)
        for a, b in pairs:
            dv_ab = dets[b].v_arcmin - dets[a].v_arcmin
            if dv_ab < 0:
                # the roll is read from the separation's angle (gamma = atan2(du, dv)); a
                # pair written the other way round has gamma near 180 deg, and the roll
                # estimate lands on the other branch (~180 deg off: P_use = 0 everywhere)
                raise InputError(
                    f"{where}: field 'pairs': pair [{names[a]!r}, {names[b]!r}] runs the "
                    f"other way (dv = v_b - v_a = {dv_ab:.4g} arcmin); expected each pair "
                    f"with its second detector at larger v (dv > 0): write it as "
                    f"[{names[b]!r}, {names[a]!r}]"
                )
        du = np.mean([dets[b].u_arcmin - dets[a].u_arcmin for a, b in pairs])
        dv = np.mean([dets[b].v_arcmin - dets[a].v_arcmin for a, b in pairs])
        if math.hypot(du, dv) < 1.0:
            # The roll is measured against the pairs' separation; a zero baseline has no lever.
            raise InputError(
                f"{where}: field 'pairs': the aligned pairs' mean offset (du, dv) = "
                f"({du:.3g}, {dv:.3g}) arcmin is too short to measure a roll (expected "
                "pairs separated in-scan, e.g. NS_sep ~72')"
            )
        return cls(
            name=name.strip(),
            freq_ghz=float(freq),
            detectors=dets,
            pairs=pairs,
            noise_jy=float(noise),
            boresight_deg=float(boresight),
            step_arcmin=float(step),
            description=description,
            source=source,
        )

    # --------------------------------------------------------------- geometry
    @property
    def n_detectors(self) -> int:
        """Number of detectors N."""
        return len(self.detectors)

    @property
    def detector_names(self) -> tuple[str, ...]:
        """Detector names in file order."""
        return tuple(d.name for d in self.detectors)

    @property
    def u_rad(self) -> np.ndarray:
        """Cross-scan offsets from the FRP at zero roll (radians), shape (N,)."""
        return np.array([d.u_arcmin for d in self.detectors]) * ARCMIN

    @property
    def v_rad(self) -> np.ndarray:
        """In-scan offsets from the FRP at zero roll (radians), shape (N,)."""
        return np.array([d.v_arcmin for d in self.detectors]) * ARCMIN

    @property
    def fwhm_arcmin(self) -> np.ndarray:
        """Beam FWHM per detector (arcmin), shape (N,)."""
        return np.array([d.fwhm_arcmin for d in self.detectors])

    @property
    def sigma_rad(self) -> np.ndarray:
        """Gaussian beam sigma per detector (radians), shape (N,): FWHM / sqrt(8 ln 2)."""
        return self.fwhm_arcmin * FWHM_TO_SIGMA * ARCMIN

    @property
    def noise_jy_per_detector(self) -> np.ndarray:
        """Binned-ring noise per detector (Jy), shape (N,) (the override or ``noise_jy``)."""
        return np.array(
            [self.noise_jy if d.noise_jy is None else d.noise_jy for d in self.detectors]
        )

    @property
    def freq_ghz_per_detector(self) -> np.ndarray:
        """Channel of each detector (GHz), shape (N,)."""
        return np.array(
            [self.freq_ghz if d.freq_ghz is None else d.freq_ghz for d in self.detectors]
        )

    @property
    def boresight_rad(self) -> float:
        """Nominal boresight angle alpha (radians)."""
        return math.radians(self.boresight_deg)

    @property
    def step_rad(self) -> float:
        """Nominal spin-axis repointing step (radians)."""
        return self.step_arcmin * ARCMIN

    def cross_scan_rad(self, rho_rad) -> np.ndarray:
        """Detector cross-scan positions ``Y_j = u_j cos(rho) - v_j sin(rho)`` (radians).

        Parameters
        ----------
        rho_rad : float or array_like, shape (...)
            Roll angle(s) of the focal plane about the FRP (radians, or an astropy
            Quantity of any angle unit).

        Returns
        -------
        ndarray, shape (..., N)

        Examples
        --------
        >>> inst = Instrument.load("planck-hfi-857")
        >>> inst.cross_scan_rad(np.zeros(3)).shape
        (3, 4)
        """
        rho = np.asarray(value_in(rho_rad, "rad", "rho_rad"), dtype=float)[..., None]
        return self.u_rad * np.cos(rho) - self.v_rad * np.sin(rho)

    def in_scan_rad(self, rho_rad) -> np.ndarray:
        """Detector in-scan positions ``u_j sin(rho) + v_j cos(rho)`` (radians), (..., N).

        ``rho_rad`` as in :meth:`cross_scan_rad` (radians, or a Quantity of any angle unit).
        """
        rho = np.asarray(value_in(rho_rad, "rad", "rho_rad"), dtype=float)[..., None]
        return self.u_rad * np.sin(rho) + self.v_rad * np.cos(rho)

    def row_extent_arcmin(self, rho_deg) -> np.ndarray:
        """Cross-scan extent of the row, ``max_j Y_j - min_j Y_j`` (arcmin), centre to centre.

        The beams' widths are not added: this is the spread of the detector centres.

        Parameters
        ----------
        rho_deg : float or array_like
            Roll angle(s) (degrees, or an astropy Quantity of any angle unit).

        Examples
        --------
        >>> inst = Instrument.load("planck-hfi-857")
        >>> float(inst.row_extent_arcmin(-1.0)) > float(inst.row_extent_arcmin(1.0))
        True
        """
        rho_deg = value_in(rho_deg, "deg", "rho_deg")
        y = self.cross_scan_rad(np.radians(np.asarray(rho_deg, dtype=float)))
        return (y.max(axis=-1) - y.min(axis=-1)) / ARCMIN

    def pair_offsets_rad(self) -> tuple[float, float]:
        """Nominal pair offsets ``(du, dv)`` averaged over the aligned pairs (radians).

        For a pair ``[a, b]``: ``du = u_b - u_a`` (cross-scan), ``dv = v_b - v_a`` (in-scan),
        so that ``C_sep = Y_b - Y_a = du cos(rho) - dv sin(rho)``.
        """
        u, v = self.u_rad, self.v_rad
        a = np.array([p[0] for p in self.pairs])
        b = np.array([p[1] for p in self.pairs])
        return float(np.mean(u[b] - u[a])), float(np.mean(v[b] - v[a]))

    @property
    def ns_sep_arcmin(self) -> float:
        """``NS_sep``: in-scan separation ``dv`` of the aligned pairs, averaged (arcmin)."""
        return self.pair_offsets_rad()[1] / ARCMIN

    @property
    def outer_radius_deg(self) -> float:
        """Distance of the outermost detector from the FRP (degrees), ``r`` of the error budget."""
        return float(np.max(np.hypot(self.u_rad, self.v_rad)) * 180.0 / math.pi)

    # ------------------------------------------------------------ identity/IO
    def _canonical(self) -> dict:
        # Only what changes the physics: renaming or re-describing an instrument must not
        # invalidate cached usability models built for the same focal plane.
        return {
            "freq_ghz": _r(self.freq_ghz),
            "boresight_deg": _r(self.boresight_deg),
            "step_arcmin": _r(self.step_arcmin),
            "noise_jy": _r(self.noise_jy),
            "detectors": [
                [
                    _r(d.u_arcmin),
                    _r(d.v_arcmin),
                    _r(d.fwhm_arcmin),
                    None if d.noise_jy is None else _r(d.noise_jy),
                    None if d.freq_ghz is None else _r(d.freq_ghz),
                ]
                for d in self.detectors
            ],
            "pairs": [list(p) for p in self.pairs],
        }

    def hash(self) -> str:
        """sha256 (16 hex chars) of the physical content (geometry, beams, noise, pairs).

        Name, description and source path are excluded.
        """
        blob = json.dumps(self._canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        """Plain-JSON description (TOML schema with u/v offsets, plus derived numbers)."""
        dets = []
        for d in self.detectors:
            row = {
                "name": d.name,
                "u_arcmin": d.u_arcmin,
                "v_arcmin": d.v_arcmin,
                "fwhm_arcmin": d.fwhm_arcmin,
            }
            if d.noise_jy is not None:
                row["noise_jy"] = d.noise_jy
            if d.freq_ghz is not None:
                row["freq_ghz"] = d.freq_ghz
            dets.append(row)
        return {
            "name": self.name,
            "description": self.description,
            "freq_ghz": self.freq_ghz,
            "boresight_deg": self.boresight_deg,
            "step_arcmin": self.step_arcmin,
            "noise_jy": self.noise_jy,
            "detectors": dets,
            "pairs": [[self.detectors[a].name, self.detectors[b].name] for a, b in self.pairs],
            "ns_sep_arcmin": self.ns_sep_arcmin,
            "outer_radius_deg": self.outer_radius_deg,
            "hash": self.hash(),
            "source": self.source,
        }


# ---------------------------------------------------------------------- helpers
def _r(x: float) -> float:
    # Round so that a TOML round trip (repr of floats) cannot change the hash.
    return float(f"{float(x):.12g}")


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{what} must be finite, got {value!r}")
    return float(value)


def _positive(value, what: str) -> float:
    x = _number(value, what)
    if x <= 0:
        raise InputError(f"{what} must be > 0, got {value!r}")
    return x


def _parse_detector(d, i: int, where: str) -> Detector:
    at = f"{where}: detector {i + 1} ([[detectors]] table {i + 1})"
    if not isinstance(d, dict):
        raise InputError(f"{at}: expected a [[detectors]] table")
    if "name" not in d:
        raise InputError(f"{at}: missing field 'name'")
    name = d["name"]
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{at}: field 'name' must be a non-empty string")
    at = f"{where}: detector {name!r}"
    unknown = set(d) - _DET_KEYS
    if unknown:
        raise InputError(
            f"{at}: unknown field(s) {', '.join(sorted(unknown))} (expected name, "
            "phi_uv_deg + theta_uv_deg or u_arcmin + v_arcmin, fwhm_arcmin, and optionally "
            "noise_jy, freq_ghz)"
        )
    has_polar = "phi_uv_deg" in d or "theta_uv_deg" in d
    has_cart = "u_arcmin" in d or "v_arcmin" in d
    if has_polar and has_cart:
        raise InputError(
            f"{at}: give either (phi_uv_deg, theta_uv_deg) or (u_arcmin, v_arcmin), not both"
        )
    if has_polar:
        for k in ("phi_uv_deg", "theta_uv_deg"):
            if k not in d:
                raise InputError(f"{at}: missing field {k!r}")
        phi = _number(d["phi_uv_deg"], f"{at}: field 'phi_uv_deg' (degrees)")
        theta = _number(d["theta_uv_deg"], f"{at}: field 'theta_uv_deg' (degrees)")
        if theta < 0:
            raise InputError(f"{at}: field 'theta_uv_deg' = {theta} must be >= 0 degrees")
        if theta > 10.0:
            raise InputError(
                f"{at}: field 'theta_uv_deg' = {theta} is too large for a focal-plane offset; "
                "theta_uv_deg is in degrees (did you give arcmin?)"
            )
        if abs(phi) > 360.0:
            raise InputError(f"{at}: field 'phi_uv_deg' = {phi} must lie in [-360, 360] degrees")
        u = theta * math.cos(math.radians(phi)) * 60.0
        v = theta * math.sin(math.radians(phi)) * 60.0
    elif has_cart:
        for k in ("u_arcmin", "v_arcmin"):
            if k not in d:
                raise InputError(f"{at}: missing field {k!r}")
        u = _number(d["u_arcmin"], f"{at}: field 'u_arcmin' (arcmin)")
        v = _number(d["v_arcmin"], f"{at}: field 'v_arcmin' (arcmin)")
        if math.hypot(u, v) > 600.0:
            raise InputError(
                f"{at}: offset (u_arcmin, v_arcmin) = ({u}, {v}) is over 10 degrees from "
                "the FRP; u_arcmin and v_arcmin are in arcmin (did you give arcsec?)"
            )
    else:
        raise InputError(
            f"{at}: missing offsets: expected (phi_uv_deg, theta_uv_deg) or (u_arcmin, v_arcmin)"
        )
    if "fwhm_arcmin" not in d:
        raise InputError(f"{at}: missing field 'fwhm_arcmin'")
    fwhm = _positive(d["fwhm_arcmin"], f"{at}: field 'fwhm_arcmin' (arcmin)")
    if fwhm < 0.2:
        raise InputError(
            f"{at}: field 'fwhm_arcmin' = {fwhm} looks like degrees; expected arcmin (e.g. 4.3)"
        )
    if fwhm > 120.0:
        # (the widest beam of a Planck-like survey is ~1 deg: LFI 30 GHz 33', WMAP K 53')
        raise InputError(
            f"{at}: field 'fwhm_arcmin' = {fwhm} is over 2 degrees; expected arcmin "
            f"(did you give arcsec? {fwhm} arcsec is {fwhm / 60:g}')"
        )
    noise = d.get("noise_jy")
    if noise is not None:
        noise = _positive(noise, f"{at}: field 'noise_jy' (Jy)")
    freq = d.get("freq_ghz")
    if freq is not None:
        freq = _positive(freq, f"{at}: field 'freq_ghz' (GHz)")
    return Detector(name.strip(), float(u), float(v), float(fwhm), noise, freq)


def _parse_pairs(raw, names: list[str], where: str) -> tuple[tuple[int, int], ...]:
    at = f"{where}: field 'pairs'"
    if not isinstance(raw, list):
        raise InputError(f"{at}: expected a list of [name_a, name_b] detector pairs")
    pairs = []
    for k, p in enumerate(raw):
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)):
            raise InputError(f"{at}[{k}]: expected [name_a, name_b], got {p!r}")
        for x in p:
            if x not in names:
                raise InputError(
                    f"{at}[{k}]: unknown detector {x!r} (detectors: {', '.join(names)})"
                )
        if p[0] == p[1]:
            raise InputError(f"{at}[{k}]: a pair needs two different detectors, got {p!r}")
        pairs.append((names.index(p[0]), names.index(p[1])))
    if len(pairs) < 2:
        raise InputError(
            f"{at}: fewer than two aligned detector pairs ({len(pairs)} given); the two-ring "
            "method needs at least two pairs (four detectors)"
        )
    used = [i for p in pairs for i in p]
    if len(used) != len(set(used)):
        raise InputError(f"{at}: a detector appears in more than one pair")
    return tuple(pairs)


def _preset_files() -> dict[str, Path]:
    return {p.stem: p for p in _PRESET_DIR.glob("*.toml")}


def list_instruments() -> list[str]:
    """Names of the shipped instrument presets, sorted.

    Examples
    --------
    >>> "planck-hfi-857" in list_instruments()
    True
    """
    return sorted(_preset_files())


def load_instrument(name_or_path: str | Path) -> Instrument:
    """Shorthand for :meth:`Instrument.load`."""
    return Instrument.load(name_or_path)


#: What the planner reads of an instrument (a stand-in object must have these).
PLANNING_ATTRIBUTES = ("noise_jy", "boresight_deg", "cross_scan_rad", "sigma_rad")


def as_instrument(instrument, name: str = "instrument", needs: tuple[str, ...] = ()) -> Instrument:
    """``instrument`` itself, or the preset / TOML file it names (:meth:`Instrument.load`).

    Parameters
    ----------
    instrument : Instrument, str, path or instrument-like object
        An :class:`Instrument`, a preset name or TOML path, or a stand-in object (a test
        double) having the attributes ``needs``.
    name : str
        The parameter named in the error message.
    needs : tuple of str
        Attributes an object other than an :class:`Instrument` must have
        (:data:`PLANNING_ATTRIBUTES` for the planner).

    Raises
    ------
    InputError
        None, a number, a container, or an object without ``needs``: naming ``name``.

    Examples
    --------
    >>> as_instrument("planck-hfi-857").name
    'planck-hfi-857'
    >>> as_instrument(857)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    catalog.errors.InputError: instrument: got 857 (int); expected an Instrument, a preset name ...
    """
    import numbers
    import os

    if isinstance(instrument, str | os.PathLike):
        return Instrument.load(instrument)
    if isinstance(instrument, Instrument):
        return instrument
    plain = instrument is None or isinstance(
        instrument, numbers.Number | bytes | list | tuple | dict | set | np.ndarray | np.bool_
    )
    missing = [a for a in needs if not hasattr(instrument, a)]
    if plain or missing:
        lacks = f", without {', '.join(missing)}" if missing and not plain else ""
        raise InputError(
            f"{name}: got {instrument!r:.60} ({type(instrument).__name__}{lacks}); expected "
            f"an Instrument, a preset name (one of {', '.join(list_instruments())}) or an "
            "instrument TOML file"
        )
    return instrument
