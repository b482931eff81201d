"""Synthesised designs on disk: one JSON file per (apparatus, uncertainty set), found by their fingerprint.

``flexarm design`` (``write_designs``) writes ``designs-<fingerprint>.json``: the tuned gains of the nominal
and of the bank's knots (``synthesize``), with each design's robustness summary. The registry
(``flexarm.controllers.design_parts``) looks for the file of its apparatus and the default set
(``find_designs``) in ``$FLEXARM_DESIGN_DIR`` and then among the files shipped with flexarm (R1's), so that
the main commands start at once.

A file holds gains, not whole designs: the design model of each knot is rebuilt from the apparatus by the
'robust' recipe the synthesis started from (``nominal_design`` / ``pendulum_design``), and the file also
keeps that start's gains, so that a file written before a change of the recipe is refused rather than
misread (``StaleDesignsError``).

Between the knots, ``SynthesisedDesigns.design(f)`` interpolates the tuning linearly, as the change of the
gains from the LQG start at each knot, added to the LQG start at f (the modal basis follows f smoothly), and
checks the result on the corners of ``flexarm.control.bank.ON_DEMAND_SET``; if the check fails, the LQG start
at f (the 'robust' recipe, which holds on the set) is used instead and the fallback is recorded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._threads import single_blas_thread
from ..errors import DataError, ParameterError
from ..params import Apparatus, Payload
from .bank import cached_pendulum_design
from .design import LQGDesign, nominal_design, pendulum_design
from .robustness import RobustnessReport, UncertaintySet, controller_statespace, robustness
from .synthesis import SynthesisResult, design_from_gains

__all__ = [
    "DESIGN_DIR_ENV",
    "FILE_VERSION",
    "SHIPPED_DIR",
    "StaleDesignsError",
    "SynthesisedDesigns",
    "designs_path",
    "find_designs",
    "fingerprint",
    "read_designs",
    "write_designs",
]

FILE_VERSION = 1
SHIPPED_DIR = Path(__file__).resolve().parent / "designs"
"""The design files shipped with flexarm (R1 on the default set)."""
DESIGN_DIR_ENV = "FLEXARM_DESIGN_DIR"
"""Environment variable: a directory searched for design files before the shipped ones."""


class StaleDesignsError(DataError):
    """A design file that does not belong to this apparatus, set or version of the design recipe."""


def _digest(obj) -> str:
    text = json.dumps({"data": obj, "version": FILE_VERSION}, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def fingerprint(apparatus: Apparatus, uncertainty: UncertaintySet | None = None) -> str:
    """'AAAAAAAAAAAA-SSSSSSSSSSSS': 12 hex digits of the SHA-256 of the apparatus's parameters, then 12 of the
    set's (canonical JSON, with the file version)."""
    unc = UncertaintySet() if uncertainty is None else uncertainty
    return f"{_digest(apparatus.to_dict())}-{_digest(dataclasses.asdict(unc))}"


def designs_path(directory: str | Path, apparatus: Apparatus, uncertainty: UncertaintySet | None = None) -> Path:
    """``directory / designs-<fingerprint>.json``."""
    return Path(directory) / f"designs-{fingerprint(apparatus, uncertainty)}.json"


def _gains(design: LQGDesign) -> dict:
    return {"c_c": controller_statespace(design)[2][0].tolist(), "L": design.L.tolist()}


def write_designs(directory: str | Path, apparatus: Apparatus, uncertainty: UncertaintySet | None,
                  nominal: SynthesisResult, bank: tuple[SynthesisResult, ...]) -> Path:
    """Write the verified designs (``synthesize``'s results) to ``designs_path(directory, ...)``; return it."""
    unc = UncertaintySet() if uncertainty is None else uncertainty
    knots = sorted(bank, key=lambda r: r.payload.floating_frequency_hz)
    data = {
        "version": FILE_VERSION, "fingerprint": fingerprint(apparatus, unc),
        "apparatus": apparatus.to_dict(), "uncertainty": dataclasses.asdict(unc),
        "nominal": {**_gains(nominal.design), "start": _gains(nominal.start), "report": nominal.report.to_dict(),
                    "objective": nominal.objective, "seconds": nominal.seconds},
        "bank": [{"frequency_hz": r.payload.floating_frequency_hz, **_gains(r.design), "start": _gains(r.start),
                  "report": r.report.to_dict(), "objective": r.objective, "start_objective": r.start_objective,
                  "worst_case_margin": r.worst_case_margin, "seconds": r.seconds} for r in knots],
    }
    path = designs_path(directory, apparatus, unc)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=None, separators=(",", ":"), default=float), encoding="utf-8")
    return path


def _rebuild(start: LQGDesign, entry: dict, what: str, path: Path, label: str) -> LQGDesign:
    ref = _gains(start)
    for key in ("c_c", "L"):
        a, b = np.asarray(entry["start"][key], dtype=float), np.asarray(ref[key], dtype=float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(b).max()))):
            raise StaleDesignsError(f"{path}: the {what}'s starting LQG is not this version's 'robust' recipe "
                                    f"(key {key}); run flexarm design again")
    return design_from_gains(start, np.asarray(entry["c_c"], dtype=float), np.asarray(entry["L"], dtype=float),
                             label=label)


@dataclass(frozen=True, eq=False)
class SynthesisedDesigns:
    """The designs of one file (``read_designs``): the nominal and the bank's knots, and designs between them.

    Attributes
    ----------
    apparatus : Apparatus
    uncertainty : UncertaintySet
    nominal : LQGDesign
    knots_hz : tuple of float          the bank's tuned frequencies, increasing
    knots : tuple of LQGDesign
    starts : tuple of LQGDesign        the LQG start of each knot (the 'robust' recipe)
    reports : dict                     label -> ``RobustnessReport.to_dict()`` as written
    path : Path
    """

    apparatus: Apparatus
    uncertainty: UncertaintySet
    nominal: LQGDesign
    knots_hz: tuple[float, ...]
    knots: tuple[LQGDesign, ...]
    starts: tuple[LQGDesign, ...]
    reports: dict
    path: Path

    def knot(self, floating_frequency_hz: float) -> LQGDesign | None:
        """The tuned design of the knot at this frequency (within 1e-9 Hz), or None."""
        hit = np.nonzero(np.abs(np.asarray(self.knots_hz) - float(floating_frequency_hz)) < 1e-9)[0]
        return self.knots[int(hit[0])] if hit.size else None

    def design(self, floating_frequency_hz: float) -> LQGDesign:
        """The tuned design at a knot, or the interpolated one between knots (unchecked; see ``checked``)."""
        f = float(floating_frequency_hz)
        if not math.isfinite(f):
            raise ParameterError(f"floating_frequency_hz must be finite, got {floating_frequency_hz!r}")
        k = np.asarray(self.knots_hz)
        knot = self.knot(f)
        if knot is not None:
            return knot
        start = cached_pendulum_design(self.apparatus, round(f, 9))
        j = int(np.clip(np.searchsorted(k, f), 1, k.size - 1)) if k.size > 1 else 0
        if k.size == 1 or f <= k[0] or f >= k[-1]:  # outside the knots: the nearest knot's tuning
            i = int(np.argmin(np.abs(k - f)))
            w = {i: 1.0}
        else:
            t = (f - k[j - 1]) / (k[j] - k[j - 1])
            w = {j - 1: 1.0 - t, j: t}
        c0, l0 = _gains_arrays(start)
        dc, dl = np.zeros_like(c0), np.zeros_like(l0)
        for i, wi in w.items():  # Δ = tuned − LQG start, at each knot
            ci, li = _gains_arrays(self.knots[i])
            cs, ls = _gains_arrays(self.starts[i])
            dc += wi * (ci - cs)
            dl += wi * (li - ls)
        return design_from_gains(start, c0 + dc, l0 + dl, label=f"pendulum {f:.2f} Hz (synthesised, interpolated)")

    @single_blas_thread
    def checked(self, floating_frequency_hz: float, uncertainty: UncertaintySet) -> tuple[LQGDesign, RobustnessReport]:
        """(design, its check on ``uncertainty``) at one frequency; the LQG start when the tuned or interpolated
        design fails the check. (BLAS on one thread: on a loaded machine a pool of BLAS threads made the LQG
        start's Riccati solutions 10x slower.)"""
        f = float(floating_frequency_hz)
        d = self.design(f)
        rep = robustness(d, self.apparatus, Payload.pendulum(f), uncertainty=uncertainty, margins=False)
        if not rep.passed:
            d = cached_pendulum_design(self.apparatus, round(f, 9))
            d = dataclasses.replace(d, label=f"{d.label} (the interpolated tuning failed the check)")
            rep = robustness(d, self.apparatus, Payload.pendulum(f), uncertainty=uncertainty, margins=False)
        return d, rep


def _gains_arrays(design: LQGDesign) -> tuple[np.ndarray, np.ndarray]:
    return controller_statespace(design)[2][0].copy(), design.L.copy()


@single_blas_thread
def read_designs(path: str | Path, apparatus: Apparatus, uncertainty: UncertaintySet | None = None
                 ) -> SynthesisedDesigns:
    """Read a design file for ``apparatus`` and the set; ``StaleDesignsError`` if it is not theirs."""
    path = Path(path)
    unc = UncertaintySet() if uncertainty is None else uncertainty
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a design file ({exc})") from None
    version = data.get("version") if isinstance(data, dict) else None
    if version != FILE_VERSION:
        raise StaleDesignsError(f"{path}: design file version {version!r}, this flexarm reads version {FILE_VERSION}")
    if data.get("fingerprint") != fingerprint(apparatus, unc):
        raise StaleDesignsError(f"{path}: written for another apparatus or uncertainty set (fingerprint "
                                f"{data.get('fingerprint')!r}, this one's {fingerprint(apparatus, unc)!r})")
    nominal = _rebuild(nominal_design(apparatus), data["nominal"], "nominal", path,
                       "nominal (rigid payload, synthesised)")
    freqs, knots, starts = [], [], []
    for entry in data["bank"]:
        f = float(entry["frequency_hz"])
        freqs.append(f)
        starts.append(pendulum_design(apparatus, f))
        knots.append(_rebuild(starts[-1], entry, f"{f:g} Hz design", path, f"pendulum {f:.2f} Hz (synthesised)"))
    reports = {"nominal": data["nominal"]["report"], **{f"{e['frequency_hz']:g} Hz": e["report"] for e in data["bank"]}}
    return SynthesisedDesigns(apparatus=apparatus, uncertainty=unc, nominal=nominal, knots_hz=tuple(freqs),
                              knots=tuple(knots), starts=tuple(starts), reports=reports, path=path)


def find_designs(apparatus: Apparatus, uncertainty: UncertaintySet | None = None) -> SynthesisedDesigns | None:
    """The design file of ``apparatus``, from ``$FLEXARM_DESIGN_DIR`` or else the shipped files; None if there is
    none. With ``uncertainty``, only that set's file; without, the default set's, or else the apparatus's file for
    any set (the newest)."""
    dirs = [Path(os.environ[DESIGN_DIR_ENV])] if os.environ.get(DESIGN_DIR_ENV) else []
    for directory in (*dirs, SHIPPED_DIR):
        path = designs_path(directory, apparatus, uncertainty)
        if path.is_file():
            return read_designs(path, apparatus, uncertainty)
        if uncertainty is None:
            head = fingerprint(apparatus).split("-")[0]
            others = sorted(directory.glob(f"designs-{head}-*.json"), key=lambda p: p.stat().st_mtime)
            for other in reversed(others):
                data = json.loads(other.read_text(encoding="utf-8"))
                unc = UncertaintySet(**{k: tuple(v) if isinstance(v, list) else v
                                        for k, v in data.get("uncertainty", {}).items()})
                return read_designs(other, apparatus, unc)
    return None
