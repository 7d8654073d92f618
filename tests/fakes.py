"""Test doubles shared by the tests: a usability model that needs no simulation, a call
counter."""

from __future__ import annotations

import numpy as np

from planner import usability
from planner.instrument import Instrument


class FakeModel:
    """A usability model with the real compatibility attributes (no simulation needed).

    ``P_use = clip(SNR / 50, 0, 1) cos^2(psi)``: simple enough to check counts by hand.
    """

    requirement_arcmin = 4.4
    settings_hash = "fakesettings0002"
    instrument_name = "planck-hfi-857"

    def __init__(self, instrument_hash):
        self.instrument_hash = instrument_hash

    def __call__(self, snr, psi_deg, rho_deg, *, requirement_arcmin=None, step_arcmin=None):
        snr, psi = np.broadcast_arrays(snr, psi_deg)
        return np.clip(snr / 50.0, 0, 1) * np.cos(np.radians(psi)) ** 2


def install_fake_loader(monkeypatch) -> list:
    """Replace ``usability.load_model`` by one returning a :class:`FakeModel`.

    The fake is made for ``planck-hfi-857``; a model file given as ``path`` gets a foreign
    instrument hash. Either way the real compatibility check runs, so a mismatched
    instrument is refused as by the real loader. Returns the list of ``path`` arguments
    the loader was called with.
    """
    inst = Instrument.load("planck-hfi-857")
    calls = []

    def load(instrument, path=None, settings=None, *, cache_dir=None, progress=None, **cover):
        calls.append(path)
        model = FakeModel(inst.hash() if path is None else "ffffffffffffffff")
        usability.check_compatible(model, instrument)
        return model

    monkeypatch.setattr(usability, "load_model", load)
    return calls


def random_calibrators(n: int, seed: int):
    """A small calibrator table: isotropic positions, half galactic, S857 of 1-30 Jy."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    return pd.DataFrame(
        {
            "name": [f"s{i}" for i in range(n)],
            "class": np.where(rng.random(n) < 0.5, "galactic", "extragalactic"),
            "ra_deg": rng.uniform(0, 360, n),
            "dec_deg": np.degrees(np.arcsin(rng.uniform(-1, 1, n))),
            "s857_jy": rng.uniform(1, 30, n),
        }
    )


def count_calls(monkeypatch, owner, name: str) -> list:
    """Wrap ``owner.name`` so that every call (still made) appends to the returned list."""
    real = getattr(owner, name)
    calls: list = []

    def counted(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(owner, name, counted)
    return calls


def sky_columns(elon_deg, elat_deg) -> dict:
    """``ra_deg, dec_deg, elon_deg, elat_deg, glon_deg, glat_deg`` of ecliptic positions:
    a test catalogue placed in the ecliptic frame, with the other columns consistent (the
    planner refuses ecliptic or galactic columns that are not those of ra/dec)."""
    import astropy.units as u
    from astropy.coordinates import FK5, BarycentricTrueEcliptic, SkyCoord

    ecl = SkyCoord(
        np.asarray(elon_deg, float) * u.deg,
        np.asarray(elat_deg, float) * u.deg,
        frame=BarycentricTrueEcliptic(equinox="J2000"),
    )
    eq = ecl.transform_to(FK5(equinox="J2000"))
    return {
        "ra_deg": eq.ra.deg,
        "dec_deg": eq.dec.deg,
        "elon_deg": np.asarray(elon_deg, float),
        "elat_deg": np.asarray(elat_deg, float),
        "glon_deg": eq.galactic.l.deg,
        "glat_deg": eq.galactic.b.deg,
    }


def quick_load_model(monkeypatch, cache_dir, record) -> list:
    """``planner.usability.load_model`` on the quick simulation grid, cached in
    ``cache_dir`` (a default model in seconds). Returns the list of the calls made, each
    entered as ``record(instrument, path, cover)`` returns it."""
    from planner import usability

    real = usability.load_model
    calls: list = []

    def small(instrument, path=None, settings=None, *, cache_dir=None, progress=None, **cover):
        calls.append(record(instrument, path, cover))
        return real(
            instrument,
            path,
            settings or usability.quick_settings(),
            cache_dir=quick_cache,
            progress=progress,
            **cover,
        )

    quick_cache = cache_dir
    monkeypatch.setattr(usability, "load_model", small)
    return calls
