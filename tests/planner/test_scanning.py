"""Scanning strategies: trajectories, parameters, presets, user strategies, errors."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from catalog.errors import InputError
from planner import scanning
from planner.scanning import Ecliptic, PythonStrategy, Sinusoidal, load_strategy

YEAR = 365.25


def _lonlat_deg(z):
    lon = np.degrees(np.arctan2(z[:, 1], z[:, 0])) % 360.0
    lat = np.degrees(np.arcsin(np.clip(z[:, 2], -1, 1)))
    return lon, lat


def test_ring_times_hourly_year():
    t = scanning.ring_times_days(YEAR)
    assert len(t) == 8766  # 365.25 * 24
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 1.0 / 24.0)
    assert len(scanning.ring_times_days(1.0, ring_hours=2.0)) == 12


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_ring_times_rejects_bad_mission(bad):
    with pytest.raises(InputError, match="mission_days"):
        scanning.ring_times_days(bad)


def test_ecliptic_follows_anti_sun_in_the_ecliptic():
    s = Ecliptic(start_lon_deg=30.0)
    # quarter-year steps: a half-turn step is exactly the branch cut of np.unwrap
    t = np.array([0.0, YEAR / 4, YEAR / 2, 3 * YEAR / 4, YEAR])
    lon, lat = _lonlat_deg(s.spin_axis(t))
    np.testing.assert_allclose(lat, 0.0, atol=1e-12)
    # one revolution per 365.25 days, starting at start_lon_deg
    np.testing.assert_allclose(
        np.unwrap(np.radians(lon)), np.radians([30, 120, 210, 300, 390]), atol=1e-12
    )


def test_ecliptic_hourly_step_is_2p46_arcmin():
    z = Ecliptic().ring_axes(YEAR)
    step = np.degrees(np.arccos(np.clip(np.sum(z[1:] * z[:-1], axis=1), -1, 1))) * 60
    expected = 360.0 / YEAR / 24.0 * 60.0  # arcmin per hour
    np.testing.assert_allclose(step, expected, rtol=1e-6)
    assert 2.4 < expected < 2.5


def test_sinusoidal_latitude_formula():
    a, n, phi = 8.0, 2.0, 30.0
    s = Sinusoidal(amplitude_deg=a, periods=n, phase_deg=phi)
    t = np.linspace(0, YEAR, 97)
    lon_expected = 360.0 / YEAR * t
    lon, lat = _lonlat_deg(s.spin_axis(t))
    np.testing.assert_allclose(np.unwrap(np.radians(lon)), np.radians(lon_expected), atol=1e-12)
    np.testing.assert_allclose(lat, a * np.sin(np.radians(n * lon_expected + phi)), atol=1e-10)
    # peak latitude at t=0 for n=1, phi=90
    _, lat0 = _lonlat_deg(Sinusoidal(amplitude_deg=10, periods=1, phase_deg=90).spin_axis([0.0]))
    assert lat0[0] == pytest.approx(10.0, abs=1e-10)


def test_sinusoidal_zero_amplitude_is_ecliptic_bit_for_bit():
    e = Ecliptic(start_lon_deg=12.5).ring_axes(YEAR)
    s = Sinusoidal(amplitude_deg=0.0, periods=3, phase_deg=45, start_lon_deg=12.5).ring_axes(YEAR)
    assert np.array_equal(e, s)


@pytest.mark.parametrize(
    "strategy",
    [
        Ecliptic(start_lon_deg=12.5),
        Ecliptic(rate_deg_per_day=-0.9, ring_hours=0.5),
        Sinusoidal(amplitude_deg=7.0, periods=2.0, phase_deg=30.0, start_lon_deg=200.0),
    ],
)
@pytest.mark.parametrize("mission_days", [YEAR, 30.0, 4 * YEAR])
def test_ring_axes_are_the_spin_axis_at_the_ring_times(strategy, mission_days):
    # the built-in strategies share the longitude terms between calls: the same floats
    # as the trajectory evaluated at the ring times, every time, and unit vectors
    t = strategy.ring_times_days(mission_days)
    for _ in range(2):
        z = strategy.ring_axes(mission_days)
        assert np.array_equal(z, strategy.spin_axis(t))
        z[:] = 0.0  # a caller may scribble on its copy: the next call is unaffected
    np.testing.assert_allclose(np.linalg.norm(strategy.ring_axes(mission_days), axis=1), 1.0)


def test_a_subclass_with_its_own_trajectory_keeps_it_in_ring_axes():
    class Tilted(Sinusoidal):
        def spin_axis(self, t_days):
            z = super().spin_axis(t_days)
            return np.stack([z[:, 0], z[:, 2], -z[:, 1]], axis=-1)

    s = Tilted(amplitude_deg=5.0, periods=1.0)
    t = s.ring_times_days(30.0)
    assert np.array_equal(s.ring_axes(30.0), s.spin_axis(t))
    assert not np.allclose(s.ring_axes(30.0), Sinusoidal(5.0, 1.0).ring_axes(30.0))


def test_sinusoidal_steps_exceed_the_ecliptic_step():
    z = Sinusoidal(amplitude_deg=10, periods=4).ring_axes(YEAR)
    step = np.degrees(np.arccos(np.clip(np.sum(z[1:] * z[:-1], axis=1), -1, 1))) * 60
    base = 360.0 / YEAR / 24.0 * 60.0
    assert step.max() > 1.2 * base
    assert step.min() >= base * (1 - 1e-6) * np.cos(np.radians(10))


def test_amplitude_above_ten_refused_citing_solar_panels():
    with pytest.raises(InputError, match="solar-panel"):
        Sinusoidal(amplitude_deg=12)
    with pytest.raises(InputError, match="solar-panel"):
        load_strategy("sinusoidal", amplitude_deg=10.5)
    s = load_strategy("sinusoidal", amplitude_deg=12, force=True)
    _, lat = _lonlat_deg(s.spin_axis(np.linspace(0, YEAR, 1000)))
    assert lat.max() == pytest.approx(12.0, abs=0.01)


def test_a_drift_rate_in_radians_per_day_is_refused():
    # 0.0172 rad/day is the anti-Sun rate: read as deg/day the axis moved 6 deg a year
    with pytest.raises(InputError, match=r"radians per day; expected degrees per day \(0\.9856;"):
        Ecliptic(rate_deg_per_day=0.0172)
    with pytest.raises(InputError, match="radians per day"):
        Sinusoidal(5.0, 1.0, 0.0, rate_deg_per_day=-0.01720)
    assert Ecliptic(rate_deg_per_day=0.05).params["rate_deg_per_day"] == 0.05  # a slow drift


def test_unknown_strategy_lists_valid_ones():
    with pytest.raises(InputError) as e:
        load_strategy("spiral")
    assert "ecliptic" in str(e.value) and "sinusoidal" in str(e.value)


def test_unknown_parameter_lists_valid_ones():
    with pytest.raises(InputError) as e:
        load_strategy("ecliptic", amplitude_deg=3)
    msg = str(e.value)
    assert "amplitude_deg" in msg and "start_lon_deg" in msg and "rate_deg_per_day" in msg


def test_bad_parameter_value():
    with pytest.raises(InputError, match="periods"):
        load_strategy("sinusoidal", periods="two")


def test_presets_and_list():
    names = {s["name"]: s for s in scanning.list_strategies()}
    assert set(names) >= {"ecliptic", "sinusoidal"}
    assert {"amplitude_deg", "periods", "phase_deg"} <= set(names["sinusoidal"]["params"])
    e = load_strategy("ecliptic")
    assert isinstance(e, Ecliptic) and e.params["rate_deg_per_day"] == pytest.approx(360 / YEAR)
    s = load_strategy("sinusoidal", amplitude_deg=5, periods=2, phase_deg=40)
    assert isinstance(s, Sinusoidal)
    assert s.to_dict()["params"]["amplitude_deg"] == 5.0
    assert s.hash() != load_strategy("sinusoidal", amplitude_deg=5, periods=2).hash()
    assert s.hash() == load_strategy("sinusoidal", amplitude_deg=5, periods=2, phase_deg=40).hash()


def test_user_toml_strategy(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        'name = "mine"\nclass = "sinusoidal"\n[params]\namplitude_deg = 4.0\nperiods = 3\n'
    )
    s = load_strategy(f)
    assert isinstance(s, Sinusoidal) and s.params["amplitude_deg"] == 4.0
    assert load_strategy(f, amplitude_deg=2.0).params["amplitude_deg"] == 2.0
    # the user's name labels the outputs, and survives a start date; the class is recorded
    assert s.to_dict()["name"] == "mine" and s.to_dict()["class"] == "sinusoidal"
    assert s.label().startswith("mine(") and s.at_start("2010-01-01").name == "mine"
    np.testing.assert_array_equal(s.spin_axis([0.0, 50.0]), Sinusoidal(4, 3).spin_axis([0, 50]))
    assert "class" not in Sinusoidal(4, 3).to_dict()  # presets keep the plain shape
    bad = tmp_path / "bad.toml"
    bad.write_text('class = "helix"\n')
    with pytest.raises(InputError, match="helix"):
        load_strategy(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("class = \n")
    with pytest.raises(InputError, match="TOML"):
        load_strategy(broken)
    with pytest.raises(InputError, match="not found"):
        load_strategy(tmp_path / "missing.toml")


USER_CODE = textwrap.dedent(
    """
    import numpy as np

    class Polar:
        ring_hours = 2.0

        def __init__(self, tilt_deg=0.0):
            self.tilt = np.radians(tilt_deg)

        def spin_axis(self, t):
            t = np.asarray(t, float)
            return np.stack([np.full_like(t, np.sin(self.tilt)), np.zeros_like(t),
                             np.full_like(t, np.cos(self.tilt))], -1)

    class NotUnit:
        def spin_axis(self, t):
            return np.ones((len(t), 3))
    """
)


def test_python_strategy_from_file(tmp_path):
    f = tmp_path / "userstrat.py"
    f.write_text(USER_CODE)
    s = load_strategy(f"{f}:Polar", tilt_deg=90.0)
    assert isinstance(s, PythonStrategy) and s.name == "Polar"
    z = s.ring_axes(1.0)
    assert z.shape == (12, 3)  # ring_hours = 2 from the user class
    np.testing.assert_allclose(z, np.tile([1.0, 0.0, 0.0], (12, 1)), atol=1e-15)
    with pytest.raises(InputError, match="unknown parameter"):
        load_strategy(f"{f}:Polar", spin=3)
    with pytest.raises(InputError, match="unit"):
        load_strategy(f"{f}:NotUnit").ring_axes(1.0)
    with pytest.raises(InputError, match="no attribute"):
        load_strategy(f"{f}:Missing")
    toml = tmp_path / "py.toml"
    toml.write_text(f'python = "{f}:Polar"\n[params]\ntilt_deg = 0.0\n')
    np.testing.assert_allclose(load_strategy(toml).spin_axis([0.0]), [[0.0, 0.0, 1.0]], atol=1e-15)


def test_a_toml_without_a_name_is_labelled_by_its_file(tmp_path):
    f = tmp_path / "slow_drift.toml"
    f.write_text('class = "ecliptic"\n[params]\nrate_deg_per_day = 0.9\n')
    s = load_strategy(f)
    assert s.name == "slow_drift" and s.to_dict()["class"] == "ecliptic"
    assert load_strategy("ecliptic").name == "ecliptic"  # the preset keeps its own


def test_toml_python_path_is_found_beside_the_toml(tmp_path, monkeypatch):
    sub = tmp_path / "strat"
    sub.mkdir()
    (sub / "userstrat.py").write_text(USER_CODE)
    toml = sub / "py.toml"
    toml.write_text('python = "userstrat.py:Polar"\n')
    monkeypatch.chdir(tmp_path)  # not the TOML's folder
    assert isinstance(load_strategy(toml), PythonStrategy)
    (sub / "missing.toml").write_text('python = "nope.py:Polar"\n')
    with pytest.raises(InputError, match=r"nope\.py not found \(looked for .*strat/nope\.py or"):
        load_strategy(sub / "missing.toml")
    both = sub / "both.toml"
    both.write_text('class = "ecliptic"\npython = "userstrat.py:Polar"\n')
    with pytest.raises(InputError, match="both class = 'ecliptic' and python"):
        load_strategy(both)


def test_a_python_strategy_toml_is_named_and_checked_like_the_others(tmp_path):
    # its name was the class's: two files of one class with other parameters shared
    # reports/Polar/ and the second run replaced the first's
    (tmp_path / "userstrat.py").write_text(USER_CODE)
    a, b = tmp_path / "tilt_a.toml", tmp_path / "tilt_b.toml"
    a.write_text('name = "polar-30"\npython = "userstrat.py:Polar"\n[params]\ntilt_deg = 30.0\n')
    b.write_text('python = "userstrat.py:Polar"\n[params]\ntilt_deg = 60.0\n')
    sa, sb = load_strategy(a), load_strategy(b)
    assert (sa.name, sb.name) == ("polar-30", "tilt_b")
    assert sa.to_dict()["source"]["python"] == "userstrat.py:Polar"
    assert sa.with_params(tilt_deg=10.0).name == "polar-30"
    text = tmp_path / "text.toml"
    text.write_text('python = "userstrat.py:Polar"\n[params]\ntilt_deg = "7.5"\n')
    with pytest.raises(InputError, match=r"text\.toml: \[params\] tilt_deg = '7\.5' is text"):
        load_strategy(text)
    typo = tmp_path / "typo.toml"
    typo.write_text('python = "userstrat.py:Polar"\n[params]\ntilt = 7.5\n')
    with pytest.raises(InputError, match=r"typo\.toml: strategy 'Polar': unknown parameter"):
        load_strategy(typo)


@pytest.mark.parametrize(
    "line, needle",
    [
        ('amplitude_deg = "7.5"', "amplitude_deg='7.5' is text; expected a number"),
        ('force = "yes"', "force='yes'; expected true or false"),
        ('ring_hours = "1"', "ring_hours='1' is text"),
    ],
)
def test_toml_values_of_the_wrong_type_are_refused(tmp_path, line, needle):
    f = tmp_path / "typed.toml"
    f.write_text(f'class = "sinusoidal"\n[params]\n{line}\n')
    with pytest.raises(InputError, match=needle):
        load_strategy(f)


def test_a_module_that_is_a_file_in_the_current_folder_gets_a_hint(tmp_path, monkeypatch):
    (tmp_path / "mystrat_hint.py").write_text(USER_CODE)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match=r"give its path \(mystrat_hint\.py:Polar\)"):
        load_strategy("mystrat_hint:Polar")


DRIFT_CODE = textwrap.dedent(
    """
    import numpy as np

    class Drift:
        def __init__(self, start_lon_deg=0.0, rate=1.0):
            self.lon0, self.rate = np.radians(start_lon_deg), np.radians(rate)

        def spin_axis(self, t):
            lon = self.lon0 + self.rate * np.asarray(t, float)
            return np.stack([np.cos(lon), np.sin(lon), np.zeros_like(lon)], -1)
    """
)


def test_python_strategy_records_its_code_and_defaults_and_takes_a_start(tmp_path):
    import hashlib

    f = tmp_path / "drift.py"
    f.write_text(DRIFT_CODE)
    s = load_strategy(f"{f}:Drift")
    d = s.to_dict()
    assert d["params"] == {"start_lon_deg": 0.0, "rate": 1.0}  # the constructor's defaults
    assert d["ring_hours"] == 1.0
    assert d["source"] == {
        "python": f"{f}:Drift",
        "file": str(f.absolute()),
        "sha256": hashlib.sha256(f.read_bytes()).hexdigest(),
    }
    # --start sets the class's own start_lon_deg (the anti-Sun longitude of the date)
    late = s.at_start("2009-08-13")
    assert abs(late.params["start_lon_deg"] - 320.3) < 1.0
    assert late.to_dict()["source"] == d["source"]
    lon = np.degrees(np.arctan2(*late.spin_axis([0.0])[0, 1::-1])) % 360
    assert abs(lon - late.params["start_lon_deg"]) < 1e-9
    f.write_text(DRIFT_CODE + "\n# edited\n")
    assert load_strategy(f"{f}:Drift").hash() != s.hash()  # other code, other strategy


def test_python_strategy_from_module(tmp_path, monkeypatch):
    (tmp_path / "mystrats.py").write_text(USER_CODE)
    monkeypatch.syspath_prepend(str(tmp_path))
    s = load_strategy("mystrats:Polar")
    np.testing.assert_allclose(s.spin_axis([0.0, 1.0])[:, 2], 1.0)
    with pytest.raises(InputError, match="cannot import"):
        load_strategy("no_such_module_xyz:Thing")


def test_python_strategy_adapter_instance():
    class Fixed:
        def spin_axis(self, t):
            return np.tile([0.0, 1.0, 0.0], (len(np.atleast_1d(t)), 1))

    s = PythonStrategy(Fixed())
    assert s.spin_axis([0.0, 1.0, 2.0]).shape == (3, 3)
    with pytest.raises(InputError, match="spin_axis"):
        PythonStrategy(object())


@pytest.mark.parametrize(
    ("date", "anti_sun_deg"),
    [("2009-03-20T12:00", 180.0), ("2009-06-21T06:00", 270.0), ("2009-12-21T18:00", 90.0)],
)
def test_start_date_sets_anti_sun_longitude(date, anti_sun_deg):
    # Near the equinoxes and solstices the Sun's ecliptic longitude is 0, 90, 270 deg.
    lon = scanning.anti_sun_lon_deg(date)
    assert abs((lon - anti_sun_deg + 180) % 360 - 180) < 1.0
    s = load_strategy("ecliptic").at_start(date)
    z_lon, _ = _lonlat_deg(s.spin_axis([0.0]))
    assert abs((z_lon[0] - lon + 180) % 360 - 180) < 1e-9


def test_bad_start_date():
    with pytest.raises(InputError, match="start"):
        Ecliptic().at_start("not a date")


def test_a_module_strategy_records_its_file(tmp_path, monkeypatch):
    import hashlib

    (tmp_path / "mystrats_file.py").write_text(USER_CODE)
    monkeypatch.syspath_prepend(str(tmp_path))
    src = load_strategy("mystrats_file:Polar").to_dict()["source"]
    f = tmp_path / "mystrats_file.py"
    assert src["python"] == "mystrats_file:Polar" and src["file"] == str(f.absolute())
    assert src["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest()


def test_a_package_strategy_is_hashed_by_the_file_that_defines_it(tmp_path, monkeypatch):
    # the hash was of the package's __init__.py: an edit of the class's own file kept the
    # key, and --resume reused parts of the old code
    pkg = tmp_path / "wobblepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .impl import Polar\n")
    (pkg / "impl.py").write_text(USER_CODE)
    monkeypatch.syspath_prepend(str(tmp_path))
    src = load_strategy("wobblepkg:Polar").to_dict()["source"]
    assert src["file"] == str((pkg / "impl.py").absolute())


def test_a_python_strategy_toml_keeps_text_that_is_not_a_number(tmp_path):
    code = textwrap.dedent(
        """
        import numpy as np

        class Mode:
            def __init__(self, mode="cycloid", tilt_deg=5.0):
                self.mode = mode

            def spin_axis(self, t):
                t = np.asarray(t, float)
                return np.stack([np.cos(t), np.sin(t), 0 * t], -1)
        """
    )
    (tmp_path / "mode.py").write_text(code)
    f = tmp_path / "m.toml"
    f.write_text('python = "mode.py:Mode"\n[params]\nmode = "precession"\n')
    assert load_strategy(f).params["mode"] == "precession"
    f.write_text('python = "mode.py:Mode"\n[params]\ntilt_deg = "7.5"\n')
    with pytest.raises(InputError, match=r"tilt_deg = '7\.5' is text; expected a number"):
        load_strategy(f)
