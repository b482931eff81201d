"""Every parameter has a physical range, refused outside it where the value enters, naming key, range and value."""

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

import flexarm as fa
from flexarm.control.robustness import UncertaintySet, perturbed_apparatus
from flexarm.errors import ConfigError, ParameterError
from flexarm.feasibility import check_usable

R1 = fa.Apparatus.reference()
SECTIONS = {"beam": fa.Beam, "hub": fa.Hub, "pad": fa.Pad, "pendulum": fa.Pendulum, "sensors": fa.Sensors,
            "timing": fa.Timing}
CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"


def test_every_field_has_a_range_and_the_docstring_states_it():
    for table, cls in SECTIONS.items():
        names = {f.name for f in dataclasses.fields(cls)}
        assert set(cls.ranges) == names, table
        for name, r in cls.ranges.items():
            assert math.isfinite(r.lo) and math.isfinite(r.hi) and r.lo < r.hi
            assert f"``{name}``: {r.text()}" in cls.__doc__
            # R1's value lies inside its range
            assert r.lo <= getattr(getattr(R1, table), name) <= r.hi, (table, name)


def _outside(r):
    """A value beyond each end of the range (for integer keys, integers)."""
    above = r.hi * 10 if r.hi > 0 else r.hi + 1
    below = r.lo / 10 if r.lo > 0 else r.lo - 1
    if isinstance(r.lo, int) and isinstance(r.hi, int):
        above, below = int(r.hi) + 1, int(r.lo) - 1
    return above, below


@pytest.mark.parametrize(("table", "name"), [(t, n) for t, c in SECTIONS.items() for n in c.ranges])
def test_just_outside_either_end_is_refused_naming_the_key_and_the_range(table, name, tmp_path):
    r = SECTIONS[table].ranges[name]
    above, below = _outside(r)
    # The ends themselves are allowed (checked on the section alone: cross-key checks are not the point).
    base = getattr(R1, table)
    if table == "pendulum":  # min_length_m < pivot_height_m as well: give each the other's extreme
        base = base.replace(min_length_m=fa.Pendulum.ranges["min_length_m"].lo) if name == "pivot_height_m" else \
            base.replace(pivot_height_m=fa.Pendulum.ranges["pivot_height_m"].hi)
    for end in (r.lo, r.hi):
        if (table, name) == ("pendulum", "min_length_m") and end == r.hi:
            continue  # must also stay below pivot_height_m, whose range ends at the same 10 m
        base.replace(**{name: end})
    for bad in (above, below):
        cls = SECTIONS[table]
        if (bad < 0 and name in cls._nonneg + cls._integers) or (bad <= 0 and name in cls._positive):
            continue  # a sign error keeps its own message ("must be >= 0"), tested in test_params.py
        with pytest.raises(ParameterError, match=rf"^{table}\.{name} = {re.escape(repr(bad))}.* is outside its "
                                                 rf"physical range {re.escape(r.text())}"):
            R1.replace(**{table: {name: bad}})
        path = tmp_path / "arm.toml"
        path.write_text(f"[{table}]\n{name} = {bad!r}\n".replace("inf", "1e999"))
        with pytest.raises(ConfigError, match=rf"arm\.toml: {table}\.{name} = .* is outside its physical range"):
            fa.Apparatus.from_toml(path, check=False)


@pytest.mark.parametrize(("toml", "key"), [
    ("[sensors]\nvision_latency_frames = 1000000000000\n", r"sensors\.vision_latency_frames"),  # was MemoryError
    ("[pad]\nmass_kg = 1e-300\n", r"pad\.mass_kg"),  # was ZeroDivisionError in floating_frequency_for
    ("[pendulum]\nbob_mass_kg = 1e-300\n", r"pendulum\.bob_mass_kg"),
    ("[pendulum]\npivot_height_m = 1e308\n", r"pendulum\.pivot_height_m"),  # were accepted, overflowing later
    ("[sensors]\nvision_bias_x_m = 1e308\n", r"sensors\.vision_bias_x_m"),
    ("[sensors]\nvision_position_noise_m = 1e308\n", r"sensors\.vision_position_noise_m"),
    ("[sensors]\npendulum_noise_rad = 1e308\n", r"sensors\.pendulum_noise_rad"),
    ("[beam]\nyoungs_modulus_pa = 1e308\n", r"beam\.youngs_modulus_pa"),  # blamed timing.control_rate_hz
    ("[pad]\nmass_kg = 1e308\n", r"pad\.mass_kg"),
    ("[hub]\nfriction_n_m_s = 1e308\n", r"hub\.friction_n_m_s"),
    ("[beam]\ndamping_beta_s = 1e308\n", r"beam\.damping_beta_s"),
    ("[timing]\nmax_integration_step_s = 1e308\n", r"timing\.max_integration_step_s"),  # diverged at 1.57 s
])
def test_the_reported_inputs_get_one_clear_error_naming_the_toml_key(toml, key, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: {key} = \S+.* is outside its physical range "
                                          r"\[\S+, \S+\]") as info:
        fa.Apparatus.from_toml(path)
    assert "control_rate_hz" not in str(info.value) or "timing" in key


def test_the_ranges_are_not_too_tight():
    # Every plant of the default ±20 % uncertainty set, corners and random draws, is a valid apparatus.
    for point in UncertaintySet().points(R1):
        perturbed_apparatus(R1, point)
    # The two arms of issue 19, whole (the experiments' check included).
    short = R1.replace(beam={"length_m": 0.6, "thickness_m": 0.007}, pad={"mass_kg": 3.0},
                       hub={"inertia_kg_m2": 0.08})
    long = R1.replace(beam={"length_m": 1.2}, hub={"inertia_kg_m2": 0.15}, pad={"mass_kg": 4.0})
    for arm in (short, long):
        check_usable(arm)
    # Every campaign's parameter overrides stay within the ranges at their extremes (campaigns/*.toml use
    # relative errors of R1 and absolute sensor, friction and latency values).
    for path in sorted(CAMPAIGNS.glob("*.toml")):
        data = tomllib.loads(path.read_text())
        for table in [data.get("defaults", {}), *data.get("scenario", [])]:
            for key, value in table.items():
                values = next(iter(value.values())) if isinstance(value, dict) else value
                values = values if isinstance(values, list) else [values]
                for section, cls in SECTIONS.items():
                    field = key.removeprefix(f"{section}_") if section == "hub" else key
                    if field in cls.ranges:
                        for v in values:
                            if isinstance(v, int | float) and not isinstance(v, bool):
                                getattr(R1, section).replace(**{field: type(getattr(getattr(R1, section), field))(v)})
