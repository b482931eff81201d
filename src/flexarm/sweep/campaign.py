"""Campaign files: what a Monte Carlo study varies, read from TOML and expanded into trials.

A campaign file has a ``[campaign]`` table, an optional ``[defaults]`` table and one or more
``[[scenario]]`` tables::

    [campaign]
    name = "default"
    seed = 6                     # the campaign seed: every case gets its own spawned SeedSequence
    repeats = 2                  # cases per grid point (each with its own seed and random draws)
    controllers = ["adaptive", "nominal", "oracle", "rls-str", "multiple-model"]
    config = "arm.toml"          # optional: the apparatus the controllers are designed for (default R1),
                                 # relative to the campaign file

    [defaults]                   # merged into every [[scenario]] that does not set the key itself
    pad_mass_error = {uniform = [-0.1, 0.1]}

    [[scenario]]
    name = "disturbance"
    payload = ["free", "locked"]
    pendulum_hz = [1.2, 1.5, 1.8, 2.1, 2.5]
    second_impulse_s = {uniform = [7.5, 8.5]}

A parameter's value is a constant (a number or a string), an array (a grid: the cases are the Cartesian
product of every grid in the table, times ``repeats``), or an inline table with one distribution, drawn
for each case from that case's own generator: ``{uniform = [lo, hi]}``, ``{loguniform = [lo, hi]}``,
``{normal = [mean, sd]}`` or ``{choice = [a, b, ...]}``. Every value a distribution can give lies in the
key's allowed range (the table below), or the file is refused: ``uniform`` and ``loguniform`` check their ends;
``normal`` is the normal truncated at mean ± 4 sd (``NORMAL_TRUNCATION_SD``; a draw beyond is drawn again, which
happens with probability 6.3e-5), and that interval must lie in the range: ``{normal = [0.5, 0.2]}`` for
``impulse_n_s`` (> 0) is refused, as it could draw −0.3 N·s. The parameters (``PARAMETERS``):

==========================  ====================  =================================================================
key                         scenarios             meaning
==========================  ====================  =================================================================
payload                     both                  'free' (released as the scenario says), 'locked', 'rigid'
pendulum_hz                 both                  true floating frequency of the pendulum, Hz
duration_s                  both                  simulated time, s, at most 3600 (``MAX_DURATION_S``)
pad_mass_error              both                  relative error of the design model: truth = design × (1 + e)
beam_stiffness_error        both                  (Young's modulus), |e| <= 0.5
hub_inertia_error           both
bob_mass_error              both                  (the pendulum's bob)
hub_friction_factor         both                  truth hub friction = factor × the design's ``[hub] friction_n_m_s``
                                                  (an error if the design's is 0, as R1's is: use the next key)
hub_friction_n_m_s          both                  truth hub viscous friction, N·m·s (absolute; not with the factor)
vision_latency_frames       both                  the truth's vision latency, whole frames, 0-10 (the controllers
                                                  keep designing for the design apparatus's latency)
vision_position_noise_m     both                  sensor noise of the truth apparatus (``[sensors]`` keys)
vision_yaw_noise_rad        both
encoder_counts_per_rev      both
vision_dropout_probability  both
impulse_n_s                 disturbance           size of the first tip impulse (and of the second by default), N·s
second_impulse_n_s          disturbance           size of the second impulse, N·s
first_impulse_s             disturbance           event times, s (first impulse < release < second impulse)
release_s                   both                  disturbance: release at rest; drop-and-slew: release + slew start
second_impulse_s            disturbance           the excitation, s
impulse_duration_s          disturbance           half-sine pulse duration, s
slew_rad                    drop-and-slew         slew of the payload angle, rad
slew_duration_s             drop-and-slew         quintic slew duration, s
hold_angle_deg              drop-and-slew         angle the pendulum is held at before the release, degrees
==========================  ====================  =================================================================

Seeds: case ``i`` of a campaign with seed ``S`` draws its random parameters from
``SeedSequence(S, spawn_key=(i, 0))`` and its sensor noise from ``SeedSequence(S, spawn_key=(i, 1))``
(the children ``SeedSequence(S).spawn(...)`` would give), so any trial can be rerun alone from its row.
Every controller of a case runs on the same parameters and the same noise (common random numbers).

Errors: a malformed file raises ``CampaignError`` naming the key; an impossible case (a floating frequency
outside the geometry, event times out of order) raises ``CampaignError`` when the campaign is expanded,
before any trial runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers import CONTROLLERS as _REGISTRY
from ..errors import ConfigError, FlexarmError
from ..feasibility import load_apparatus
from ..params import Apparatus, read_toml
from ..sim.scenarios import MAX_DURATION_S
from .cases import check_case

__all__ = ["CONTROLLERS", "NORMAL_TRUNCATION_SD", "PARAMETERS", "Campaign", "CampaignError", "Trial", "load_campaign",
           "parse_campaign"]


class CampaignError(ConfigError):
    """A malformed campaign file or an impossible trial; the message names the key (and the case)."""


CONTROLLERS = ("adaptive", *(c for c in _REGISTRY if c != "adaptive"))
"""The registry's controllers (``flexarm.controllers.CONTROLLERS``), the adaptive one first: a campaign's default."""
"""Controllers a campaign can run: the self-tuning regulator, the nominal and oracle LQGs and the two baselines
of ``flexarm.adapt.baselines``."""

_BOTH = ("disturbance", "drop-and-slew")
_DIST = ("disturbance",)
_DROP = ("drop-and-slew",)
# key -> (type, scenarios, check, description of the check)
PARAMETERS: dict[str, tuple[type, tuple[str, ...], Any, str]] = {
    "payload": (str, _BOTH, lambda v: v in ("free", "locked", "rigid"), "one of 'free', 'locked', 'rigid'"),
    "pendulum_hz": (float, _BOTH, lambda v: v > 0, "> 0"),
    "duration_s": (float, _BOTH, lambda v: 0 < v <= MAX_DURATION_S,
                   f"within (0, {MAX_DURATION_S:g}] (flexarm.sim.scenarios.MAX_DURATION_S)"),
    "pad_mass_error": (float, _BOTH, lambda v: abs(v) <= 0.5, "within [-0.5, 0.5]"),
    "beam_stiffness_error": (float, _BOTH, lambda v: abs(v) <= 0.5, "within [-0.5, 0.5]"),
    "hub_inertia_error": (float, _BOTH, lambda v: abs(v) <= 0.5, "within [-0.5, 0.5]"),
    "bob_mass_error": (float, _BOTH, lambda v: abs(v) <= 0.5, "within [-0.5, 0.5]"),
    "hub_friction_factor": (float, _BOTH, lambda v: v >= 0, ">= 0"),
    "hub_friction_n_m_s": (float, _BOTH, lambda v: v >= 0, ">= 0"),
    "vision_latency_frames": (int, _BOTH, lambda v: 0 <= v <= 10, "an integer within [0, 10]"),
    "vision_position_noise_m": (float, _BOTH, lambda v: v >= 0, ">= 0"),
    "vision_yaw_noise_rad": (float, _BOTH, lambda v: v >= 0, ">= 0"),
    "encoder_counts_per_rev": (int, _BOTH, lambda v: v > 0, "a positive integer"),
    "vision_dropout_probability": (float, _BOTH, lambda v: 0 <= v <= 1, "within [0, 1]"),
    "impulse_n_s": (float, _DIST, lambda v: v > 0, "> 0"),
    "second_impulse_n_s": (float, _DIST, lambda v: v > 0, "> 0"),
    "first_impulse_s": (float, _DIST, lambda v: v >= 0, ">= 0"),
    "release_s": (float, _BOTH, lambda v: v >= 0, ">= 0"),
    "second_impulse_s": (float, _DIST, lambda v: v >= 0, ">= 0"),
    "impulse_duration_s": (float, _DIST, lambda v: v > 0, "> 0"),
    "slew_rad": (float, _DROP, lambda v: math.isfinite(v), "finite"),
    "slew_duration_s": (float, _DROP, lambda v: v > 0, "> 0"),
    "hold_angle_deg": (float, _DROP, lambda v: abs(v) < 90, "within (-90, 90)"),
}
_DEFAULTS = {"payload": "free", "pendulum_hz": 1.8}
NORMAL_TRUNCATION_SD = 4.0
"""``{normal = [mean, sd]}`` draws from the normal truncated at ``mean ± NORMAL_TRUNCATION_SD × sd`` (a draw
beyond is drawn again: probability 6.3e-5), and that interval must lie in the key's allowed range."""
_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")
_CAMPAIGN_KEYS = ("name", "seed", "repeats", "controllers", "config")


@dataclass(frozen=True)
class Trial:
    """One run of one controller on one case of a campaign: everything needed to run it anywhere.

    Attributes
    ----------
    trial_id : str
        ``"c{case:05d}-{controller}"``, unique in the campaign.
    case : int
        Index of the case (the grid point and repeat); its seeds are spawned with this key.
    controller : str
        One of ``CONTROLLERS``.
    scenario : str
        'disturbance' or 'drop-and-slew'.
    params : dict
        The case's parameters (every key of ``PARAMETERS`` that applies, random ones drawn).
    campaign_seed : int
    design : dict
        ``Apparatus.to_dict()`` of the apparatus the controllers are designed for.
    """

    trial_id: str
    case: int
    controller: str
    scenario: str
    params: dict[str, Any]
    campaign_seed: int
    design: dict[str, Any] = field(repr=False)

    @property
    def sensor_seed(self) -> np.random.SeedSequence:
        """``SeedSequence(campaign_seed, spawn_key=(case, 1))``: the sensor noise of this case."""
        return np.random.SeedSequence(self.campaign_seed, spawn_key=(self.case, 1))


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign file (see the module docstring); ``trials()`` expands and validates it."""

    name: str
    seed: int
    repeats: int
    controllers: tuple[str, ...]
    scenarios: tuple[dict[str, Any], ...]
    design: Apparatus = field(default_factory=Apparatus.reference)
    source: str = ""

    @property
    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the trials (a results directory belongs to one campaign)."""
        blob = json.dumps({"seed": self.seed, "repeats": self.repeats, "controllers": self.controllers,
                           "scenarios": self.scenarios, "design": self.design.to_dict()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def cases(self) -> list[tuple[str, dict[str, Any]]]:
        """(scenario name, parameters) of every case, in case order, random parameters drawn."""
        out: list[tuple[str, dict[str, Any]]] = []
        for block in self.scenarios:
            name = block["name"]
            spec = {k: v for k, v in block.items() if k != "name"}
            grids = {k: v for k, v in spec.items() if isinstance(v, list)}
            keys = list(grids)
            for combo in itertools.product(*(grids[k] for k in keys)):
                for _ in range(self.repeats):
                    i = len(out)
                    rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i, 0)))
                    params = dict(_DEFAULTS)
                    params.update(dict(zip(keys, combo, strict=True)))
                    for k in sorted(spec):
                        v = spec[k]
                        if isinstance(v, dict):
                            params[k] = _draw(k, v, rng)
                        elif not isinstance(v, list):
                            params[k] = v
                    out.append((name, params))
        return out

    def trials(self) -> list[Trial]:
        """Every trial (case × controller), each case checked first: raises ``CampaignError`` on the first
        impossible one, before anything runs."""
        design = self.design.to_dict()
        out = []
        for i, (name, params) in enumerate(self.cases()):
            try:
                check_case(self.design, name, params)
            except FlexarmError as exc:
                shown = ", ".join(f"{k}={v!r}" for k, v in sorted(params.items()))
                raise CampaignError(f"impossible trial: case {i} ({name}; {shown}): {exc}") from None
            for ctrl in self.controllers:
                out.append(Trial(trial_id=f"c{i:05d}-{ctrl}", case=i, controller=ctrl, scenario=name,
                                 params=params, campaign_seed=self.seed, design=design))
        return out


def _draw(key: str, spec: dict[str, Any], rng: np.random.Generator) -> Any:
    (kind, args), = spec.items()
    typ = PARAMETERS[key][0]
    if kind == "choice":
        v = args[int(rng.integers(len(args)))]
    elif kind == "uniform":
        v = float(rng.uniform(args[0], args[1]))
    elif kind == "loguniform":
        v = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    else:  # the normal truncated at mean ± NORMAL_TRUNCATION_SD sd, by rejection
        mean, sd = args
        while True:
            v = float(rng.normal(mean, sd))
            if abs(v - mean) <= NORMAL_TRUNCATION_SD * sd:
                break
    return round(v) if typ is int else v


# -- validation ------------------------------------------------------------------------------------------------
def _check_value(where: str, key: str, value: Any) -> Any:
    typ, _, check, expected = PARAMETERS[key]
    if typ is str:
        ok = isinstance(value, str)
    elif typ is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    if not ok or not check(value):
        raise CampaignError(f"{where}.{key} must be {expected} ({typ.__name__}), got {value!r}")
    return value


def _check_spec(where: str, key: str, value: Any) -> Any:
    """A parameter spec: constant, grid (array) or distribution (inline table); returns it cleaned."""
    if key not in PARAMETERS:
        raise CampaignError(f"{where}: unknown key {key!r}; known keys: {', '.join(PARAMETERS)}")
    if isinstance(value, list):
        if not value:
            raise CampaignError(f"{where}.{key}: an empty grid")
        return [_check_value(where, key, v) for v in value]
    if isinstance(value, dict):
        if len(value) != 1 or next(iter(value)) not in _DISTRIBUTIONS:
            raise CampaignError(f"{where}.{key} must be a constant, an array (grid) or a table with one of "
                                f"{', '.join(_DISTRIBUTIONS)}, got {value!r}")
        (kind, args), = value.items()
        if not isinstance(args, list) or (kind != "choice" and len(args) != 2) or not args:
            raise CampaignError(f"{where}.{key}.{kind} must be an array [{'a, b, ...' if kind == 'choice' else 'a, b'}]"
                                f", got {args!r}")
        if kind == "choice":
            return {kind: [_check_value(where, key, v) for v in args]}
        if PARAMETERS[key][0] is str:
            raise CampaignError(f"{where}.{key}: a {kind} distribution needs a numeric key, use choice")
        a, b = (float(x) if isinstance(x, int | float) and not isinstance(x, bool) else math.nan for x in args)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise CampaignError(f"{where}.{key}.{kind} needs two finite numbers, got {args!r}")
        if kind in ("uniform", "loguniform"):
            if not a < b or (kind == "loguniform" and a <= 0):
                raise CampaignError(f"{where}.{key}.{kind} needs {'0 < ' if kind == 'loguniform' else ''}lo < hi, "
                                    f"got {args!r}")
            _check_value(where, key, a)
            _check_value(where, key, b)
        else:
            if b < 0:
                raise CampaignError(f"{where}.{key}.normal needs a standard deviation >= 0, got {args!r}")
            lo, hi = a - NORMAL_TRUNCATION_SD * b, a + NORMAL_TRUNCATION_SD * b
            for end in (lo, hi):
                try:
                    _check_value(where, key, round(end) if PARAMETERS[key][0] is int else end)
                except CampaignError:
                    raise CampaignError(
                        f"{where}.{key}.normal = [{a:g}, {b:g}] can draw {end:.4g} (its mean ± "
                        f"{NORMAL_TRUNCATION_SD:g} sd spans [{lo:.4g}, {hi:.4g}]), but {key} must be "
                        f"{PARAMETERS[key][3]}: give a smaller sd, or a uniform distribution") from None
        return {kind: [a, b]}
    return _check_value(where, key, value)


def parse_campaign(data: dict[str, Any], *, base_dir: str | Path = ".", source: str = "") -> Campaign:
    """Build a ``Campaign`` from the parsed TOML tables (see the module docstring).

    Raises
    ------
    CampaignError
        An unknown table or key, a wrong type or value, a parameter given to a scenario it does not apply to;
        the message names the key.
    """
    where0 = source or "campaign"
    unknown = set(data) - {"campaign", "defaults", "scenario"}
    if unknown:
        raise CampaignError(f"{where0}: unknown table(s) {sorted(unknown)}; tables: [campaign], [defaults], "
                            "[[scenario]]")
    head = data.get("campaign")
    if not isinstance(head, dict):
        raise CampaignError(f"{where0}: a [campaign] table is required")
    bad = set(head) - set(_CAMPAIGN_KEYS)
    if bad:
        raise CampaignError(f"campaign: unknown key(s) {sorted(bad)}; keys: {', '.join(_CAMPAIGN_KEYS)}")
    name = head.get("name", Path(source).stem if source else "campaign")
    if not isinstance(name, str) or not name:
        raise CampaignError(f"campaign.name must be a non-empty string, got {name!r}")
    seed = head.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"campaign.seed must be a non-negative integer (required), got {seed!r}")
    repeats = head.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise CampaignError(f"campaign.repeats must be a positive integer, got {repeats!r}")
    ctrls = head.get("controllers", list(CONTROLLERS))
    if not isinstance(ctrls, list) or not ctrls or any(c not in CONTROLLERS for c in ctrls) \
            or len(set(ctrls)) != len(ctrls):
        raise CampaignError(f"campaign.controllers must be a non-empty array of distinct names from "
                            f"{', '.join(CONTROLLERS)}, got {ctrls!r}")
    design = Apparatus.reference()
    if "config" in head:
        if not isinstance(head["config"], str):
            raise CampaignError(f"campaign.config must be a path string, got {head['config']!r}")
        try:
            design = load_apparatus(Path(base_dir) / head["config"])
        except ConfigError as exc:
            raise CampaignError(f"campaign.config: {exc}") from None
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise CampaignError(f"defaults must be a table, got {defaults!r}")
    defaults = {k: _check_spec("defaults", k, v) for k, v in defaults.items()}
    blocks = data.get("scenario")
    if not isinstance(blocks, list) or not blocks or not all(isinstance(b, dict) for b in blocks):
        raise CampaignError(f"{where0}: at least one [[scenario]] table is required")
    scenarios = []
    for j, block in enumerate(blocks):
        where = f"scenario[{j}]"
        sname = block.get("name")
        if sname not in _BOTH:
            raise CampaignError(f"{where}.name must be one of {', '.join(map(repr, _BOTH))}, got {sname!r}")
        merged: dict[str, Any] = {"name": sname}
        for k, v in defaults.items():
            if sname in PARAMETERS[k][1] and k not in block:
                merged[k] = v
        for k, v in block.items():
            if k == "name":
                continue
            cleaned = _check_spec(where, k, v)
            if sname not in PARAMETERS[k][1]:
                raise CampaignError(f"{where}.{k} does not apply to the {sname} scenario")
            merged[k] = cleaned
        if "hub_friction_factor" in merged and "hub_friction_n_m_s" in merged:
            raise CampaignError(f"{where}: give hub_friction_factor (relative to the design) or hub_friction_n_m_s "
                                "(absolute), not both (one may come from [defaults])")
        if "hub_friction_factor" in merged and design.hub.friction_n_m_s == 0:
            raise CampaignError(f"{where}.hub_friction_factor scales the design's [hub] friction_n_m_s, which is 0 "
                                "here (as in R1): the factor would change nothing; give hub_friction_n_m_s (the "
                                "truth's friction, N·m·s) instead")
        scenarios.append(merged)
    return Campaign(name=name, seed=seed, repeats=repeats, controllers=tuple(ctrls), scenarios=tuple(scenarios),
                    design=design, source=source)


def load_campaign(path: str | Path) -> Campaign:
    """Read a campaign TOML file (see the module docstring); raises ``CampaignError`` naming the key."""
    path = Path(path)
    data = read_toml(path, CampaignError, "campaign file")
    try:
        return parse_campaign(data, base_dir=path.parent, source=str(path))
    except CampaignError as exc:
        raise CampaignError(f"{path}: {exc}") from None
