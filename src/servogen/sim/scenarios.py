"""Scenarios: TOML files describing a closed-loop run, shipped in ``sim/scenarios/``.

A scenario names the robot preset, the true and the nominal camera, the trajectory, the
law, gain overrides, duration, sample time and plant integration. :func:`load_scenario`
validates it: an unknown key is an error naming the key and the file.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path

from servogen.errors import ScenarioError
from servogen.runtime.gains import Gains

_NUM = (int, float)
_TOP = {
    "name": str, "description": str, "robot": str, "backend": str, "law": str,
    "duration": _NUM, "T": _NUM, "substeps": int, "integrator": str, "elbow": str,
    "theta_hat0_factor": _NUM, "whole_step": bool, "compile": bool, "y_bound": _NUM,
    "settle": _NUM, "singular_tol": _NUM, "y0": list,
}
_CAMERA = {k: _NUM for k in ("alpha", "lam", "o3", "phi", "phi_deg", "o1", "o2", "u0", "v0",
                             "width", "height")}
_SECTIONS = {
    "camera": _CAMERA,
    "camera_nominal": dict(_CAMERA, phi_offset=_NUM),
    "trajectory": None,  # validated by make_trajectory
    "gains": {f.name: (int, float, list) for f in fields(Gains)},
    "bounds": {k: _NUM for k in "LlmMuU"},
    "plant": {"v_s": _NUM, "pi_true": list, "pi_scale": _NUM},
    "measurement": {"noise_px": _NUM, "seed": int, "quantize": bool, "frame_rate": _NUM,
                    "latency": _NUM},
}
_CHOICES = {"law": ("adaptive", "nonadaptive"), "integrator": ("rk4", "solve_ivp"),
            "elbow": ("up", "down"), "backend": ("compiled", "casadi", "sympy")}
DEFAULTS = {"backend": "casadi", "law": "adaptive", "duration": 40.0, "T": 1e-3,
            "substeps": 10, "integrator": "rk4", "elbow": "up", "theta_hat0_factor": 0.5,
            "whole_step": False, "compile": False, "y_bound": 1e4, "singular_tol": 0.02}


@dataclass
class Scenario:
    """A validated scenario: ``data`` (the TOML tables) and where it came from."""

    data: dict
    source: str = "<dict>"
    name: str = field(init=False)

    def __post_init__(self):
        validate(self.data, self.source)
        self.name = self.data.get("name", Path(self.source).stem)

    def get(self, key, default=None):
        if key in self.data:
            return self.data[key]
        return DEFAULTS.get(key, default)

    def section(self, name):
        return dict(self.data.get(name, {}))

    def copy(self):
        return Scenario(copy.deepcopy(self.data), self.source)


def _check_type(value, typ, where):
    if typ is _NUM and isinstance(value, bool):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    if not isinstance(value, typ):
        names = typ.__name__ if isinstance(typ, type) else "/".join(t.__name__ for t in typ)
        raise ScenarioError(f"{where}: expected {names}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{where}: value {value!r} is not finite")


def validate(data, source="<dict>"):
    """Check keys, types and choices; raise :class:`ScenarioError` naming key and file."""
    for key, value in data.items():
        if key in _SECTIONS:
            if not isinstance(value, dict):
                raise ScenarioError(f"{source}: [{key}] must be a table, got {value!r}")
            schema = _SECTIONS[key]
            if schema is None:
                continue
            for k2, v2 in value.items():
                if k2 not in schema:
                    raise ScenarioError(f"{source}: unknown key {k2!r} in [{key}]; "
                                        f"known keys: {sorted(schema)}")
                _check_type(v2, schema[k2], f"{source}: [{key}] {k2}")
        elif key in _TOP:
            _check_type(value, _TOP[key], f"{source}: {key}")
            if key in _CHOICES and value not in _CHOICES[key]:
                raise ScenarioError(f"{source}: {key} = {value!r}; expected one of "
                                    f"{list(_CHOICES[key])}")
            if key in ("duration", "T") and not value > 0:
                raise ScenarioError(f"{source}: {key} = {value!r} must be > 0")
        else:
            raise ScenarioError(f"{source}: unknown key {key!r}; known keys: "
                                f"{sorted(_TOP) + sorted(_SECTIONS)}")
    if "camera" in data and "phi" in data["camera"] and "phi_deg" in data["camera"]:
        raise ScenarioError(f"{source}: [camera] gives both phi and phi_deg")


def scenario_dir():
    """The folder of the packaged scenarios."""
    return Path(str(resources.files("servogen.sim") / "scenarios"))


def list_scenarios():
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def load_scenario(name_or_path):
    """Load a packaged scenario by name, or a TOML file by path (or pass a Scenario/dict)."""
    if isinstance(name_or_path, Scenario):
        return name_or_path.copy()
    if isinstance(name_or_path, dict):
        return Scenario(copy.deepcopy(name_or_path))
    s = str(name_or_path)
    path = Path(s)
    if not (path.suffix == ".toml" or path.exists()):
        path = scenario_dir() / f"{s}.toml"
        if not path.exists():
            raise ScenarioError(f"no scenario {s!r}: not a file, and not one of the packaged "
                                f"scenarios {list_scenarios()}")
    if not path.exists():
        raise ScenarioError(f"scenario file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: invalid TOML: {e}") from None
    return Scenario(data, str(path))
