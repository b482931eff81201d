"""Figure 4 as data: the payload branch (physics.md §5.2), the derived critical region, the lookup."""

import json

import numpy as np
import pytest

import flexarm as fa
from flexarm.adapt import CriticalRegion, payload_locus
from flexarm.control import nominal_design
from flexarm.control.robustness import UncertaintySet, check_plant, perturbed_apparatus
from flexarm.errors import ParameterError

R1 = fa.Apparatus.reference()

# physics.md §5.2 (REF-MODEL): floating frequency -> (f_d Hz, zeta) of the payload branch under the nominal LQG.
BRANCH = {1.2: (1.1291, 0.0111), 1.3: (1.2206, 0.0125), 1.4: (1.3116, 0.0143), 1.5: (1.4020, 0.0165),
          1.6: (1.4918, 0.0191), 1.7: (1.5811, 0.0222), 1.8: (1.6698, 0.0258), 1.9: (1.7579, 0.0298),
          2.0: (1.8454, 0.0345), 2.1: (1.9322, 0.0398), 2.2: (2.0184, 0.0458), 2.3: (2.1039, 0.0527),
          2.4: (2.1886, 0.0605), 2.5: (2.2722, 0.0695)}


@pytest.fixture(scope="module")
def locus():
    """Figure 4 as physics.md §5 prints it: its nominal recipe, the region of §5.3 with ±10 % clearance."""
    return payload_locus(R1, frequencies_hz=np.round(np.arange(1.2, 2.501, 0.05), 3),
                         design=nominal_design(R1, recipe="physics-md"), robust=False)


@pytest.fixture(scope="module")
def robust_locus():
    """The default: the robust nominal design, the region derived over the uncertainty set's corners."""
    return payload_locus(R1)


def test_branch_reproduces_physics_md(locus):
    for f, (fd, zeta) in BRANCH.items():
        s = locus.critical_poles[np.argmin(np.abs(locus.frequencies_hz - f))]
        assert s.imag / (2 * np.pi) == pytest.approx(fd, rel=5e-3)
        assert -s.real / abs(s) == pytest.approx(zeta, abs=5e-3)


def test_branch_is_monotone_and_inside_the_region(locus):
    assert np.all(np.diff(locus.critical_poles.imag) > 0)
    assert locus.region.contains(locus.critical_poles).all()
    # The region is derived from the branch: its edges sit the stated margins beyond the branch's extremes.
    fd = locus.critical_poles.imag / (2 * np.pi)
    assert locus.region.f_lo_hz == pytest.approx(0.9 * fd.min())
    assert locus.region.f_hi_hz == pytest.approx(1.08 * fd.max())
    assert locus.region.zeta_lo < 0  # slightly unstable roots are caught


def test_no_nominal_or_insensitive_pole_in_region_even_with_model_errors(locus):
    assert locus.region_clear
    assert not locus.region.contains(locus.nominal_poles).any()
    others = locus.other_poles[np.isfinite(locus.other_poles)]
    assert not locus.region.contains(others).any()
    assert locus.perturbed_poles.size > 8 * locus.nominal_poles.size  # the ±10 % cases were really checked


def test_rigid_payload_roots(locus):
    # physics.md §5.2: 3.229 Hz / 0.339 and 5.431 Hz / 0.757 below 10 Hz, every root stable (max Re −2.49).
    low = locus.nominal_poles[np.abs(locus.nominal_poles) < 2 * np.pi * 10]
    fn = np.sort(np.abs(low) / (2 * np.pi))
    np.testing.assert_allclose(fn, [3.229, 5.431], rtol=2e-3)
    assert locus.nominal_poles.real.max() == pytest.approx(-2.49, abs=0.01)


def test_robust_region_holds_the_branch_of_every_plant_of_the_set(robust_locus):
    loc = robust_locus
    assert np.all(np.diff(loc.critical_poles.imag) > 0)  # the lookup is monotone
    assert loc.region.contains(loc.critical_poles).all()
    # The payload pole of each corner of the set, at both ends of the band: 2 x 64 of them, all inside.
    assert loc.set_branch_poles.size == 2 * len(UncertaintySet(n_random=0).points(R1))
    assert loc.region.contains(loc.set_branch_poles).all()
    assert loc.region_clear
    # And a plant the region was not derived from (a random draw of the set) has its branch inside too.
    point = UncertaintySet(n_random=1, seed=3).points(R1)[-1]
    c = check_plant(nominal_design(R1), perturbed_apparatus(R1, point), fa.Payload.pendulum(1.73), region=loc.region)
    assert c.branch_in_region and not c.other_in_region
    assert loc.set_unstable == 0


def test_the_printed_nominal_is_unstable_on_the_set():
    # physics.md §6.2's recipe goes unstable at EI −10 %: the robust locus counts the plants it cannot hold.
    loc = payload_locus(R1, frequencies_hz=[1.2, 1.85, 2.5], design=nominal_design(R1, recipe="physics-md"))
    assert loc.set_unstable > 0
    assert not loc.region_clear


def test_lookup_inverts_the_branch(locus):
    np.testing.assert_allclose(locus.lookup(locus.critical_poles), locus.frequencies_hz, rtol=1e-12)
    # Between grid points the interpolation error is second order: check at 1.83 Hz, computed exactly.
    exact = payload_locus(R1, frequencies_hz=[1.82, 1.83, 1.84], design=nominal_design(R1, recipe="physics-md"),
                          robust=False).critical_poles[1]
    assert locus.lookup(exact) == pytest.approx(1.83, abs=2e-4)
    # Slope ≈ 1/0.84–0.92 (physics.md §5.3): below the table the extrapolation continues it.
    assert locus.lookup(locus.critical_poles[0] - 0.5j) < 1.2


def test_json_has_the_documented_keys(locus, tmp_path):
    data = json.loads(locus.to_json(tmp_path / "locus.json").read_text())
    for key in ("frequencies_hz", "critical_poles", "nominal_poles", "critical_region", "lookup"):
        assert key in data
    assert set(data["critical_region"]) >= {"f_lo_hz", "f_hi_hz", "zeta_lo", "zeta_hi"}
    assert len(data["critical_poles"]) == len(data["frequencies_hz"])
    assert CriticalRegion.from_dict(data["critical_region"]) == locus.region


def test_region_geometry():
    r = CriticalRegion(1.0, 2.0, -0.05, 0.12)
    s = lambda f, z: 2 * np.pi * f * (-z + 1j * np.sqrt(1 - z * z))  # noqa: E731
    assert r.contains([s(1.5, 0.0), s(1.5, 0.1), s(1.5, -0.04)]).all()
    assert not r.contains([s(0.9, 0.0), s(2.1, 0.0), s(1.5, 0.2), s(1.5, -0.1)]).any()
    assert r.contains_z(np.exp(np.array([s(1.5, 0.02)]) / 60), 1 / 60).all()
    v = r.vertices()
    assert v.shape == (4, 2)
    with pytest.raises(ParameterError):
        CriticalRegion(2.0, 1.0, 0.0, 0.1)
