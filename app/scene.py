"""Scene files: loading, ``--set`` overrides and validation.

``load_scene(path, overrides=())`` reads a YAML scene, applies ``key.path=value``
overrides, validates everything and returns a frozen :class:`Scene`.
``parse_scene(data, source, base_dir)`` does the same for an already-loaded
mapping.  Every problem raises :class:`epdem.errors.UserError` with one line::

    <source>: <key.path>: <what is wrong> (<fix or hint>)

Key paths use dots and list indices exactly like ``--set`` does
(``particles.3.radius``, ``materials.glass.friction``), so a path from an
error can be pasted into an override.  The schema is documented in
``docs/scenes.md``.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any, Iterable, NoReturn

import numpy as np
import yaml

from . import generators
from . import materials as M
from .errors import UserError
from .yaml_io import load_yaml, parse_value
from epdem.kernels.laws import registry
from epdem.kernels.walls import registry as wall_types
from epdem.kernels.walls.frames import unit
from epdem.kernels.model_names import MODEL_NAMES

__all__ = [
    "Scene",
    "Material",
    "PairProps",
    "WallSpec",
    "StageSpec",
    "RecordSpec",
    "ParticleArrays",
    "RIGID",
    "RIGID_MATERIAL",
    "CONTACT_MODELS",
    "load_scene",
    "parse_scene",
    "apply_overrides",
    "load_yaml",
]

CONTACT_MODELS = MODEL_NAMES
ROLLING_LAWS = ("spring", "constant")
PERIODIC_MIN_RADII = 7.2  # 3 cells of 2 r_max + the 0.4 r_max skin (epdem.runner.SKIN_FRACTION)
#: the models whose preset takes a viscous normal damping (the scene key normal_damping)
DAMPING_MODELS = tuple(name for name, p in registry.PRESETS.items() if p.optional_damping)
#: the models whose normal law has compile-time variants (the scene key normal_unloading)
UNLOADING_MODELS = tuple(name for name, p in registry.PRESETS.items() if registry.law("normal", p.normal).variants)
#: the models whose tangential law has compile-time variants (the scene key tangential_history)
HISTORY_MODELS = tuple(name for name, p in registry.PRESETS.items()
                       if registry.law("tangential", p.tangential).variants)
PRECISIONS = ("f64", "f32")
RIGID = "rigid"

# Overlap tolerated between two particles read from the same file (a settled
# packing written by an earlier run has small contact overlaps), as a fraction
# of the smaller radius. A file item's `overlap_tolerance` replaces it for that
# file and, when given, also tolerates overlaps with the particles of other file
# items (a packing settled on a floor that is read from another file).
FILE_OVERLAP_TOLERANCE = 0.01


# ============================================================================
# Data classes
# ============================================================================

@dataclass(frozen=True)
class Material:
    """One particle/wall material (SI units).  ``index`` is its position in
    ``Scene.material_names`` (the value stored in ``ParticleArrays.material_index``);
    the built-in ``rigid`` material has index -1."""

    name: str
    index: int
    youngs_modulus: float          # Pa
    poisson_ratio: float           # -
    density: float                 # kg/m^3
    friction: float = 0.5          # sliding friction coefficient
    restitution: float | None = None
    yield_stress: float | None = None      # Pa
    ca_hat: float | None = None            # plastic.ca_hat (dimensionless)
    kc_hat: float | None = None            # plastic.kc_hat (dimensionless)
    normal_stiffness: float | None = None  # N/m
    tangential_stiffness: float | None = None  # N/m
    rolling_friction: float = 0.0
    rigid: bool = False


RIGID_MATERIAL = Material(name=RIGID, index=-1, youngs_modulus=math.inf, poisson_ratio=0.0,
                          density=math.inf, friction=0.0, rigid=True)


@dataclass(frozen=True)
class PairProps:
    """Contact properties between two materials (``pairs`` entry)."""

    materials: tuple[str, str]
    friction: float
    restitution: float | None = None
    rolling_friction: float | None = None


@dataclass(frozen=True)
class WallSpec:
    """A wall.  ``geometry`` holds the type's keys with vectors as float
    tuples, normals/axes normalised, plus derived keys (see docs/scenes.md)."""

    type: str
    name: str
    material: str
    remove_at: float | None
    velocity: tuple[float, float, float]
    geometry: dict


@dataclass(frozen=True)
class StageSpec:
    """A stage: runs for ``duration`` or until the total kinetic energy drops
    below ``kinetic_energy_below`` (capped by ``max_time``, if given).
    ``remove_walls`` are removed at the start of the stage."""

    name: str
    duration: float | None
    kinetic_energy_below: float | None = None
    max_time: float | None = None
    remove_walls: tuple[str, ...] = ()


@dataclass(frozen=True)
class RecordSpec:
    """``track_contacts`` is ``"none"``, ``"first_yielding"`` (see
    ``first_yielding``) or ``"pairs"`` (see ``track_pairs``: tuples
    ``(i, j)`` of particle ids or ``(i, "wallname")``)."""

    enabled: bool
    every: float
    color_by: str
    track_contacts: str = "none"
    first_yielding: int | None = None
    track_pairs: tuple[tuple[int, int | str], ...] = ()
    path: str | None = None


@dataclass(frozen=True, eq=False)
class PourSpec:
    """A generator that pours: its ``count`` particles (ids ``ids``, in insertion order) enter
    the inlet ``region`` at ``rate`` per second from ``start`` on, with ``velocity``."""

    item: str                       # "particles.<index>"
    kind: str                       # region shape: box | cylinder | cone
    region: dict
    rate: float                     # particles/s
    start: float                    # s
    velocity: tuple[float, float, float]
    seed: int
    ids: np.ndarray                 # (count,) int64


@dataclass(frozen=True, eq=False)
class ParticleArrays:
    position: np.ndarray          # (N, 3) float64, m
    velocity: np.ndarray          # (N, 3) float64, m/s
    angular_velocity: np.ndarray  # (N, 3) float64, rad/s
    radius: np.ndarray            # (N,) float64, m
    material_index: np.ndarray    # (N,) int32, index into Scene.material_names
    frozen: np.ndarray            # (N,) bool
    poured: np.ndarray            # (N,) int32, index into Scene.pours (−1: present from the start); the
    #                               position of a poured particle is a placeholder (its inlet's centre)

    @property
    def count(self) -> int:
        return int(self.radius.shape[0])

    def __len__(self) -> int:
        return self.count


@dataclass(frozen=True, eq=False)
class Scene:
    name: str
    source: str
    contact_model: str
    precision: str
    dt: float | str                 # seconds, or "auto"
    dt_safety: float
    max_speed: float | None
    duration: float
    gravity: np.ndarray             # (3,) float64, m/s^2
    domain_min: np.ndarray          # (3,) float64, m
    domain_max: np.ndarray          # (3,) float64, m
    periodic: tuple[bool, bool, bool]
    contact_slots: int | None       # per particle; None = auto (from the radii, epdem.runner.slot_capacities)
    rolling_resistance: str         # "spring" | "constant": the law used where rolling_friction > 0
    normal_damping: float
    normal_unloading: str           # the elastoplastic NFD's unloading law (epdem.materials.NORMAL_UNLOADING_LAWS)
    tangential_history: str         # how the VQZ TFD carries its history (epdem.materials.TANGENTIAL_HISTORIES)
    materials: dict[str, Material]
    pairs: dict[frozenset, PairProps]
    particles: ParticleArrays
    walls: tuple[WallSpec, ...]
    stages: tuple[StageSpec, ...]
    record: RecordSpec
    report: dict | None
    raw: dict
    description: str = ""
    pours: tuple[PourSpec, ...] = ()
    domain_auto: bool = False       # the box came from `domain: auto` (epdem.auto_domain)

    @property
    def material_names(self) -> list[str]:
        """Material names in definition order (the order of material_index)."""
        return list(self.materials)

    @property
    def dt_is_auto(self) -> bool:
        return self.dt == "auto"

    @property
    def n_particles(self) -> int:
        return self.particles.count

    def material(self, name: str) -> Material:
        """A defined material or the built-in rigid one."""
        if name == RIGID:
            return RIGID_MATERIAL
        return self.materials[name]

    def wall(self, name: str) -> WallSpec:
        for w in self.walls:
            if w.name == name:
                return w
        raise KeyError(name)

    def contact_props(self, a: str, b: str) -> PairProps:
        """Effective friction / restitution / rolling friction between materials
        ``a`` and ``b`` (either may be ``rigid``).

        A ``pairs`` entry wins; its omitted restitution / rolling_friction fall
        back as below.  Same material: that material's values.  With
        ``rigid``: the other material's values.  Otherwise (only possible for
        materials no particle uses together): the smaller of the two values.
        """
        ma, mb = self.material(a), self.material(b)
        if ma.rigid and not mb.rigid:
            ma = mb
        elif mb.rigid and not ma.rigid:
            mb = ma
        fr = min(ma.friction, mb.friction)
        res = _min_opt(ma.restitution, mb.restitution)
        rol = min(ma.rolling_friction, mb.rolling_friction)
        entry = self.pairs.get(frozenset((a, b)))
        if entry is not None:
            fr = entry.friction
            if entry.restitution is not None:
                res = entry.restitution
            if entry.rolling_friction is not None:
                rol = entry.rolling_friction
        return PairProps(materials=(a, b), friction=fr, restitution=res, rolling_friction=rol)


def _min_opt(x, y):
    if x is None:
        return y
    if y is None:
        return x
    return min(x, y)


# ============================================================================
# Overrides
# ============================================================================

def _describe(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"true/false value {str(v).lower()}"
    if isinstance(v, int):
        return f"integer {v}"
    if isinstance(v, float):
        return f"number {v!r}"
    if isinstance(v, str):
        s = v if len(v) <= 40 else v[:37] + "..."
        return f"text {s!r}"
    if isinstance(v, list):
        return f"a list of {len(v)} item{'s' if len(v) != 1 else ''}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


def apply_overrides(data: Any, overrides: Iterable[str]) -> Any:
    """Return a deep copy of ``data`` with ``key.path=value`` overrides applied.

    Values are parsed as YAML (``[0,0,-2]``, ``1e-5``, ``auto``, ``true``).
    Path segments index lists by number (``particles.0.velocity``); a missing
    key in a mapping is created (intermediate mappings too), so a misspelt
    key reaches validation and is reported there with a suggestion.
    """
    data = copy.deepcopy(data) if data is not None else {}
    for ov in overrides or ():
        if not isinstance(ov, str) or "=" not in ov:
            raise UserError(f"--set {ov}: expected key.path=value "
                            "(e.g. --set materials.glass.friction=0.3)")
        key, _, text = ov.partition("=")
        key = key.strip()
        segs = key.split(".")
        if not key or any(not s.strip() for s in segs):
            raise UserError(f"--set {ov}: empty key in {key!r} (write key.path=value, e.g. --set dt=1e-6)")
        segs = [s.strip() for s in segs]
        try:
            value = parse_value(text)
        except yaml.YAMLError as exc:
            raise UserError(f"--set {key}: cannot parse the value {text!r}: "
                            f"{' '.join(str(getattr(exc, 'problem', exc)).split())} "
                            "(quote text values, write lists as [a, b, c])") from None
        cur = data
        for k, seg in enumerate(segs):
            last = k == len(segs) - 1
            here = ".".join(segs[:k]) or "the top level"
            if isinstance(cur, dict):
                if last:
                    cur[seg] = value
                else:
                    nxt = cur.get(seg)
                    if nxt is None:
                        nxt = cur[seg] = {}
                    cur = nxt
            elif isinstance(cur, list):
                if not seg.isdigit():
                    raise UserError(f"--set {key}: {here} is a list, so {seg!r} must be an index "
                                    f"(use a number from 0 to {len(cur) - 1})")
                idx = int(seg)
                if idx >= len(cur):
                    rng = f"0..{len(cur) - 1}" if cur else "none, the list is empty"
                    raise UserError(f"--set {key}: {'.'.join(segs[:k + 1])}: index {idx} is out of range "
                                    f"({here} has {len(cur)} item{'s' if len(cur) != 1 else ''}: {rng})")
                if last:
                    cur[idx] = value
                else:
                    nxt = cur[idx]
                    if nxt is None:
                        nxt = cur[idx] = {}
                    cur = nxt
            else:
                raise UserError(f"--set {key}: cannot set {seg!r} inside {here}: it is "
                                f"{_describe(cur)}, not a mapping or a list")
    return data


# ============================================================================
# Validation helpers
# ============================================================================

_MISSING = object()


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


_NUMERIC_TEXT = re.compile(r"^\s*[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?\s*$")


def _as_number(v: Any) -> Any:
    """Numbers pass; text that is plainly a decimal number (e.g. '1e-5', which
    plain PyYAML reads as text) becomes a float; anything else is returned
    unchanged for the caller to reject."""
    if isinstance(v, str) and _NUMERIC_TEXT.match(v):
        return float(v)
    return v


def _num_text(x: float) -> str:
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


class _Checker:
    def __init__(self, source: str):
        self.source = source

    # -- errors --
    def fail(self, path: str, what: str, hint: str | None = None) -> NoReturn:
        msg = f"{self.source}: " + (f"{path}: " if path else "") + what
        if hint:
            msg += f" ({hint})"
        raise UserError(" ".join(msg.splitlines()))

    # -- structure --
    def mapping(self, v: Any, path: str, what: str = "a mapping of keys") -> dict:
        if not isinstance(v, dict):
            self.fail(path, f"expected {what} (got {_describe(v)})")
        return v

    def items(self, v: Any, path: str, what: str = "a list", nonempty: bool = False) -> list:
        if not isinstance(v, list):
            self.fail(path, f"expected {what} (got {_describe(v)})")
        if nonempty and not v:
            self.fail(path, "must not be empty")
        return v

    def keys(self, d: dict, path: str, allowed: Iterable[str], required: Iterable[str] = (),
             hints: dict[str, str] | None = None) -> None:
        allowed = list(allowed)
        for k in d:
            if not isinstance(k, str):
                self.fail(path, f"key {k!r} is not text", "keys are names like 'friction'; quote it if it is a name")
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1, cutoff=0.6)
                if close:
                    self.fail(path, f"unknown key {k!r}", f"did you mean {close[0]!r}?")
                self.fail(path, f"unknown key {k!r}", "allowed keys: " + ", ".join(allowed))
        for k in required:
            if d.get(k) is None:
                hint = (hints or {}).get(k)
                self.fail(path, f"missing required key {k!r}", hint)

    # -- scalars --
    def number(self, d: dict, key: str, path: str, default: Any = _MISSING, *,
               gt: float | None = None, ge: float | None = None,
               lt: float | None = None, le: float | None = None,
               hint: str | None = None) -> Any:
        p = _join(path, key)
        v = d.get(key)
        if v is None:
            if default is _MISSING:
                self.fail(path, f"missing required key {key!r}", hint)
            return default
        return self.check_number(v, p, gt=gt, ge=ge, lt=lt, le=le, hint=hint)

    def check_number(self, v: Any, p: str, *, gt=None, ge=None, lt=None, le=None, hint=None) -> float:
        v = _as_number(v)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(p, f"expected a number (got {_describe(v)})", hint)
        x = float(v)
        if not math.isfinite(x):
            self.fail(p, f"must be a finite number (got {v!r})", hint)
        got = f"got {v!r}" + (f"; {hint}" if hint else "")
        if gt is not None and not x > gt:
            self.fail(p, f"must be > {_num_text(gt)}", got)
        if ge is not None and not x >= ge:
            self.fail(p, f"must be >= {_num_text(ge)}", got)
        if lt is not None and not x < lt:
            self.fail(p, f"must be < {_num_text(lt)}", got)
        if le is not None and not x <= le:
            self.fail(p, f"must be <= {_num_text(le)}", got)
        return x

    def integer(self, d: dict, key: str, path: str, default: Any = _MISSING, *,
                ge: int | None = None, hint: str | None = None) -> Any:
        p = _join(path, key)
        v = d.get(key)
        if v is None:
            if default is _MISSING:
                self.fail(path, f"missing required key {key!r}", hint)
            return default
        return self.check_integer(v, p, ge=ge, hint=hint)

    def check_integer(self, v: Any, p: str, *, ge: int | None = None, hint: str | None = None) -> int:
        v = _as_number(v)
        if isinstance(v, float) and math.isfinite(v) and v == int(v):
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(p, f"expected a whole number (got {_describe(v)})", hint)
        if ge is not None and v < ge:
            self.fail(p, f"must be >= {ge}", f"got {v}" + (f"; {hint}" if hint else ""))
        return v

    def boolean(self, d: dict, key: str, path: str, default: bool = False) -> bool:
        v = d.get(key)
        if v is None:
            return default
        if not isinstance(v, bool):
            self.fail(_join(path, key), f"expected true or false (got {_describe(v)})")
        return v

    def text(self, d: dict, key: str, path: str, default: Any = _MISSING) -> Any:
        v = d.get(key)
        if v is None:
            if default is _MISSING:
                self.fail(path, f"missing required key {key!r}")
            return default
        if not isinstance(v, str):
            self.fail(_join(path, key), f"expected text (got {_describe(v)})", "quote it if needed")
        return v

    def choice(self, d: dict, key: str, path: str, choices: Iterable[str], default: Any = _MISSING) -> Any:
        choices = list(choices)
        v = d.get(key)
        if v is None:
            if default is _MISSING:
                self.fail(path, f"missing required key {key!r}", "one of: " + ", ".join(choices))
            return default
        return self.check_choice(v, _join(path, key), choices)

    def check_choice(self, v: Any, p: str, choices: list[str]) -> str:
        if not isinstance(v, str) or v not in choices:
            close = difflib.get_close_matches(str(v), choices, n=1, cutoff=0.6) if isinstance(v, str) else []
            hint = (f"did you mean {close[0]!r}? " if close else "") + "use one of: " + ", ".join(choices)
            self.fail(p, f"unknown value {v!r}" if isinstance(v, str) else f"expected text (got {_describe(v)})",
                      hint)
        return v

    def check_wall_name(self, v: Any, p: str, names: list[str]) -> str:
        """A reference to a wall of the scene by its name."""
        if not isinstance(v, str) or v not in names:
            close = difflib.get_close_matches(str(v), names, n=1, cutoff=0.6)
            hint = (f"did you mean {close[0]!r}? " if close else "") + (
                "walls: " + ", ".join(names) if names else "there are no walls")
            self.fail(p, f"no wall named {v!r}", hint)
        return v

    def vec3(self, d: dict, key: str, path: str, default: Any = _MISSING, *, nonzero: bool = False,
             hint: str | None = None) -> Any:
        v = d.get(key)
        if v is None:
            if default is _MISSING:
                self.fail(path, f"missing required key {key!r}", hint or "a list of 3 numbers [x, y, z]")
            return default
        return self.check_vec(v, _join(path, key), 3, nonzero=nonzero)

    def check_vec(self, v: Any, p: str, n: int = 3, *, nonzero: bool = False) -> tuple:
        names = "[x, y, z]" if n == 3 else "[a, b]"
        if not isinstance(v, list) or len(v) != n:
            self.fail(p, f"expected a list of {n} numbers {names} (got {_describe(v)})")
        out = []
        for i, c in enumerate(v):
            c = _as_number(c)
            if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(float(c)):
                self.fail(p, f"component {i} must be a finite number (got {_describe(c)})",
                          f"write {names} with numbers")
            out.append(float(c))
        if nonzero and not any(out):
            self.fail(p, "must not be the zero vector", "give a direction, e.g. [0, 0, 1]")
        return tuple(out)


def _material_ref(c: _Checker, v: Any, p: str, materials: dict, allow_rigid: bool) -> str:
    if not isinstance(v, str):
        c.fail(p, f"expected a material name (got {_describe(v)})")
    if v == RIGID:
        if allow_rigid:
            return v
        c.fail(p, "particles cannot be made of the built-in 'rigid' material",
               "define a material under materials: and use its name")
    if v not in materials:
        names = list(materials) + ([RIGID] if allow_rigid else [])
        close = difflib.get_close_matches(v, names, n=1, cutoff=0.6)
        hint = (f"did you mean {close[0]!r}? " if close else "") + "defined: " + ", ".join(names)
        c.fail(p, f"unknown material {v!r}", hint)
    return v


# ============================================================================
# Schema pieces
# ============================================================================

TOP_KEYS = ("name", "description", "contact_model", "precision", "dt", "dt_safety", "max_speed",
            "duration", "gravity", "domain", "contact_slots", "rolling_resistance", "normal_damping",
            "normal_unloading", "tangential_history", "materials", "pairs", "particles", "walls", "stages", "record", "report")
TOP_REQUIRED = ("contact_model", "duration", "materials", "particles")
TOP_HINTS = {
    "contact_model": "one of: " + ", ".join(CONTACT_MODELS),
    "duration": "total simulated time in seconds, e.g. duration: 1.0",
    "domain": "e.g. domain: {min: [0, 0, 0], max: [1, 1, 1]}",
    "materials": "e.g. materials: {glass: {youngs_modulus: 6.3e10, poisson_ratio: 0.23, density: 2500, ...}}",
    "particles": "a list of particles, generators or files",
}
MATERIAL_KEYS = ("youngs_modulus", "poisson_ratio", "density", "friction", "restitution", "yield_stress",
                 "plastic", "normal_stiffness", "tangential_stiffness", "rolling_friction", "comment", "source")
MATERIAL_HINTS = {
    "youngs_modulus": "Young's modulus in Pa, > 0",
    "poisson_ratio": "Poisson's ratio, -1 < nu < 0.5",
    "density": "density in kg/m^3, > 0",
}
PAIR_KEYS = ("materials", "friction", "restitution", "rolling_friction")
EXPLICIT_KEYS = ("position", "radius", "material", "velocity", "angular_velocity", "frozen")
GENERATOR_KEYS = ("generate", "count", "material", "seed", "radius", "velocity", "frozen", "region", "pour")
POUR_KEYS = ("rate", "start")
FILE_KEYS = ("file", "material", "frozen", "velocity", "overlap_tolerance")
REGION_KEYS = {
    "box": ("min", "max"),
    "cylinder": ("point", "axis", "radius", "length"),
    "cone": ("point", "axis", "radius_bottom", "radius_top", "height"),
}
DIST_KEYS = {
    "mono": ("value",),
    "uniform": ("min", "max"),
    "normal": ("mean", "std", "min", "max"),
    "lognormal": ("median", "sigma", "min", "max"),
}
DIST_REQUIRED = {
    "mono": ("value",),
    "uniform": ("min", "max"),
    "normal": ("mean", "std"),
    "lognormal": ("median", "sigma"),
}
WALL_COMMON = ("type", "name", "material", "remove_at", "velocity")  # and each wall type's keys (epdem.kernels.walls)
STAGE_KEYS = ("name", "duration", "until", "remove_walls")
UNTIL_KEYS = ("kinetic_energy_below", "max_time")
RECORD_KEYS = ("enabled", "every", "color_by", "track_contacts", "path")
COLOR_BY = ("speed", "material")
# report types and their keys (besides `type`): what epdem.runner's hopper and chute reports read
REPORT_KEYS = {"hopper": ("orifice_wall", "bulk_density_fraction", "beverloo_c", "beverloo_k"),
               "chute": ("flow_axis",)}


# ============================================================================
# Parsing
# ============================================================================

def load_scene(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Scene:
    """Read, override (``key.path=value`` strings) and validate a scene file."""
    source = str(path)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{source}: scene file not found (check the path; relative paths start at "
                        f"{os.getcwd()})") from None
    except IsADirectoryError:
        raise UserError(f"{source}: is a folder, not a scene file (give the .yaml file)") from None
    except UnicodeDecodeError:
        raise UserError(f"{source}: not a UTF-8 text file (a scene is a YAML text file)") from None
    except OSError as exc:
        raise UserError(f"{source}: cannot read the file ({exc.strerror})") from None
    data = load_yaml(text, source)
    if data is None:
        raise UserError(f"{source}: the file is empty (see docs/scenes.md for a minimal scene)")
    data = apply_overrides(data, overrides)
    return parse_scene(data, source=source, base_dir=str(p.parent))


def parse_scene(data: dict, source: str = "<scene>", base_dir: str | os.PathLike = ".") -> Scene:
    """Validate an already-loaded scene mapping (overrides already applied)."""
    return _SceneParser(data, source, base_dir).parse()


class _Block:
    """Particles produced by one ``particles`` list item."""

    def __init__(self, index: int, kind: str, path: str):
        self.index = index
        self.kind = kind            # "explicit" | "generate" | "file"
        self.path = path            # "particles.<index>"
        self.position = np.empty((0, 3))
        self.radius = np.empty(0)
        self.velocity = (0.0, 0.0, 0.0)
        self.angular_velocity = (0.0, 0.0, 0.0)
        self.material = ""
        self.frozen = False
        self.lines: np.ndarray | None = None  # file line numbers
        self.file_name = ""
        self.overlap_tolerance: float | None = None  # file items: as given (None = default)
        self.gen: dict | None = None


class _ParticleIndex:
    """The particles of all items, concatenated in item order: which item and which of its
    particles each one is, and how an error message names it."""

    def __init__(self, blocks: list[_Block]):
        self.blocks = blocks
        self.sizes = [len(b.radius) for b in blocks]
        self.item = np.repeat(np.arange(len(blocks)), self.sizes)
        self.offset = np.concatenate([[0], np.cumsum(self.sizes)])[:-1].astype(np.int64)
        self.local = np.arange(int(sum(self.sizes))) - self.offset[self.item]
        self.frozen = np.repeat([b.frozen for b in blocks], self.sizes).astype(bool)
        self.pouring = [b for b in blocks if b.kind == "generate" and b.gen["pour"] is not None]
        self.poured = np.repeat([self.pouring.index(b) if b in self.pouring else -1 for b in blocks],
                                self.sizes).astype(np.int32)

    def which(self, pid: int) -> str:
        """'' for an explicit particle, else which particle of its item."""
        b = self.blocks[self.item[pid]]
        k = int(self.local[pid])
        if b.kind == "explicit":
            return ""
        if self.poured[pid] >= 0:
            return "the inlet centre"
        if b.kind == "generate":
            return f"generated particle {k}"
        return f"the particle on line {int(b.lines[k])} of {b.file_name}"

    def who(self, pid: int) -> str:
        """The item's path, with which of its particles."""
        w = self.which(pid)
        return self.blocks[self.item[pid]].path + (f" ({w})" if w else "")

    def where_key(self, pid: int) -> str:
        """The key of the item that placed the particle."""
        b = self.blocks[self.item[pid]]
        return {"explicit": _join(b.path, "position"), "generate": _join(b.path, "region"),
                "file": _join(b.path, "file")}[b.kind]

    def subject(self, pid: int, phrase: str, default: str = "the particle") -> str:
        """``phrase`` with the particle named in front of it."""
        w = self.which(pid) or default
        return f"{w} {phrase}" if w else phrase


def _tolerated(pos: np.ndarray, rad: np.ndarray, ix: _ParticleIndex, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Which overlapping pairs (i[k], j[k]) are tolerated: at most a fraction of the smaller
    radius per pair of items, within one file its overlap_tolerance (default
    FILE_OVERLAP_TOLERANCE), between two files the larger tolerance either of them gives
    explicitly (none given: not tolerated); never for a particle that is not from a file."""
    blocks, item = ix.blocks, ix.item
    own = np.array([(b.overlap_tolerance if b.overlap_tolerance is not None else FILE_OVERLAP_TOLERANCE)
                    if b.kind == "file" else -1.0 for b in blocks])
    given = np.array([b.overlap_tolerance if b.kind == "file" and b.overlap_tolerance is not None
                      else -1.0 for b in blocks])
    both_files = (own[item[i]] >= 0) & (own[item[j]] >= 0)
    frac = np.where(item[i] == item[j], own[item[i]], np.maximum(given[item[i]], given[item[j]]))
    frac = np.where(both_files, frac, -1.0)
    if not np.any(frac >= 0):
        return np.zeros(len(i), dtype=bool)
    dist = np.linalg.norm(pos[i] - pos[j], axis=1)
    depth = rad[i] + rad[j] - dist
    return (frac >= 0) & (depth <= frac * np.minimum(rad[i], rad[j]))


class _SceneParser:
    def __init__(self, data: Any, source: str, base_dir):
        self.c = _Checker(source)
        self.source = source
        self.base_dir = Path(base_dir)
        self.data = data

    # ------------------------------------------------------------------
    def parse(self) -> Scene:
        c = self.c
        d = c.mapping(self.data, "", "the scene to be a mapping of keys (name: value)")
        raw = copy.deepcopy(d)
        c.keys(d, "", TOP_KEYS, TOP_REQUIRED, TOP_HINTS)

        stem = Path(self.source).stem if not self.source.startswith("<") else "scene"
        name = c.text(d, "name", "", stem)
        description = c.text(d, "description", "", "")
        model = c.choice(d, "contact_model", "", tuple(registry.PRESETS))
        self.model = model
        precision = c.choice(d, "precision", "", PRECISIONS, "f64")
        duration = c.number(d, "duration", "", gt=0.0, hint="total simulated time in s")
        self.duration = duration
        dt = d.get("dt")
        if dt is None or dt == "auto":
            dt = "auto"
        elif isinstance(dt, str):
            c.fail("dt", f"expected a time step in seconds or 'auto' (got {_describe(dt)})")
        else:
            dt = c.check_number(dt, "dt", gt=0.0, hint="time step in s, or auto")
            if dt > duration:
                c.fail("dt", f"time step {dt!r} s is longer than duration {duration!r} s",
                       "use a smaller dt or dt: auto")
        dt_safety = c.number(d, "dt_safety", "", 1.0, gt=0.0, le=1.0)
        max_speed = c.number(d, "max_speed", "", None, gt=0.0, hint="largest expected impact speed in m/s")
        gravity = c.vec3(d, "gravity", "", (0.0, 0.0, -9.81))
        contact_slots = None
        if d.get("contact_slots") != "auto":
            contact_slots = c.integer(d, "contact_slots", "", None, ge=1,
                                      hint="contact-history slots per particle, or auto")
        rolling_resistance = c.choice(d, "rolling_resistance", "", ROLLING_LAWS, "spring")
        normal_damping = c.number(d, "normal_damping", "", 0.0, ge=0.0,
                                  hint="fraction of critical damping")
        if normal_damping > 0.0 and model not in DAMPING_MODELS:
            c.fail("normal_damping", f"is only used by the {' and '.join(sorted(DAMPING_MODELS))} models, not {model!r}",
                   f"{model} damps through restitution; remove normal_damping")
        normal_unloading = c.choice(d, "normal_unloading", "", M.NORMAL_UNLOADING_LAWS, M.DEFAULT_NORMAL_UNLOADING)
        if "normal_unloading" in d and model not in UNLOADING_MODELS:
            c.fail("normal_unloading", f"is only used by the {' and '.join(UNLOADING_MODELS)} model, not {model!r}",
                   "remove normal_unloading")
        tangential_history = c.choice(d, "tangential_history", "", M.TANGENTIAL_HISTORIES,
                                      M.DEFAULT_TANGENTIAL_HISTORY)
        if "tangential_history" in d and model not in HISTORY_MODELS:
            c.fail("tangential_history", f"is only used by the {' and '.join(HISTORY_MODELS)} models, not {model!r}",
                   "remove tangential_history")

        self.parse_domain(d)
        materials = self.parse_materials(d)
        self.materials = materials
        pairs = self.parse_pairs(d, materials)
        blocks = self.parse_particle_items(d, materials)
        self.blocks = blocks
        walls = self.parse_walls(d, materials)
        self.wall_names = [w.name for w in walls]
        self.check_pairs_needed(d, blocks, walls, pairs)
        stages = self.parse_stages(d, walls)
        self.build_particles(blocks)
        if self.domain_auto:
            self.set_auto_domain(blocks, walls, duration, {n for st in stages for n in st.remove_walls})
        record = self.parse_record(d, duration, walls)
        report = self.parse_report(d, walls)
        particles = self.check_particles(blocks, walls)

        return Scene(
            name=name, source=self.source, contact_model=model, precision=precision, dt=dt,
            dt_safety=dt_safety, max_speed=max_speed, duration=duration,
            gravity=np.asarray(gravity, dtype=np.float64),
            domain_min=np.asarray(self.dmin, dtype=np.float64),
            domain_max=np.asarray(self.dmax, dtype=np.float64), periodic=self.periodic,
            contact_slots=contact_slots, rolling_resistance=rolling_resistance, normal_damping=normal_damping,
            normal_unloading=normal_unloading, tangential_history=tangential_history, materials=materials, pairs=pairs, particles=particles, walls=tuple(walls),
            stages=tuple(stages), record=record, report=report, raw=raw, description=description,
            pours=self.pours, domain_auto=self.domain_auto,
        )

    # ------------------------------------------------------------------
    def parse_domain(self, d: dict) -> None:
        c = self.c
        self.domain_auto = d.get("domain", "auto") in (None, "auto")
        if self.domain_auto:  # the box is set from the particles and walls once they are known
            self.dmin = self.dmax = self.diagonal = None
            self.periodic = (False, False, False)
            return
        dom = c.mapping(d["domain"], "domain", "auto, or a mapping {min: [x, y, z], max: [x, y, z]}")
        c.keys(dom, "domain", ("min", "max", "periodic"), ("min", "max"))
        dmin = c.vec3(dom, "min", "domain")
        dmax = c.vec3(dom, "max", "domain")
        for ax, (a, b) in zip("xyz", zip(dmin, dmax)):
            if not a < b:
                c.fail("domain.max", f"must be greater than domain.min in every component "
                       f"({ax}: max {b!r} <= min {a!r})", "swap or fix the corners")
        per = dom.get("periodic")
        if per is None:
            periodic = (False, False, False)
        else:
            if not isinstance(per, list) or len(per) != 3 or not all(isinstance(x, bool) for x in per):
                c.fail("domain.periodic", f"expected a list of 3 true/false values (got {_describe(per)})",
                       "e.g. periodic: [true, false, false]")
            periodic = tuple(per)
        self.dmin, self.dmax, self.periodic = dmin, dmax, periodic
        self.diagonal = float(np.linalg.norm(np.subtract(dmax, dmin)))

    def set_auto_domain(self, blocks: list[_Block], walls: list[WallSpec], duration: float,
                        removed_by_stages: set[str]) -> None:
        """`domain: auto` (epdem.auto_domain): the box around the particles, inlets and walls, and the
        drawing size of the infinite walls that did not give one."""
        from .auto_domain import auto_domain
        present = [b for b in blocks if not (b.kind == "generate" and b.gen["pour"] is not None)]
        pos = np.concatenate([b.position for b in present]) if present else np.zeros((0, 3))
        rad = np.concatenate([b.radius for b in present]) if present else np.zeros(0)
        r_max = float(max(np.max(b.radius) for b in blocks))
        inlets = [(b.gen["kind"], b.gen["region"]) for b in blocks if b not in present]
        lo, hi, self.domain_margin = auto_domain(pos, rad, r_max, inlets, walls, duration, removed_by_stages)
        self.dmin, self.dmax = tuple(float(x) for x in lo), tuple(float(x) for x in hi)
        self.diagonal = float(np.linalg.norm(hi - lo))
        for w in walls:
            if "extent" in w.geometry and w.geometry["extent"] is None:
                w.geometry["extent"] = self.diagonal

    # ------------------------------------------------------------------
    def parse_materials(self, d: dict) -> dict[str, Material]:
        c = self.c
        mats = c.mapping(d["materials"], "materials", "a mapping of material name -> properties")
        if not mats:
            c.fail("materials", "must define at least one material")
        out: dict[str, Material] = {}
        for name, m in mats.items():
            if not isinstance(name, str):
                c.fail("materials", f"material name {name!r} is not text", f"quote it: '{name}'")
            p = _join("materials", name)
            if name == RIGID:
                c.fail(p, "the name 'rigid' is reserved for the built-in infinitely stiff wall material",
                       "choose another name; walls use material: rigid by default")
            m = c.mapping(m, p, "a mapping of material properties")
            c.keys(m, p, MATERIAL_KEYS, ("youngs_modulus", "poisson_ratio", "density"), MATERIAL_HINTS)
            E = c.number(m, "youngs_modulus", p, gt=0.0, hint="Pa")
            nu = c.number(m, "poisson_ratio", p, gt=-1.0, lt=0.5)
            rho = c.number(m, "density", p, gt=0.0, hint="kg/m^3")
            fr = c.number(m, "friction", p, 0.5, ge=0.0)
            e = c.number(m, "restitution", p, None, gt=0.0, le=1.0)
            self.require(m, p, name, "restitution", e)
            ys = c.number(m, "yield_stress", p, None, gt=0.0, hint="Pa")
            self.require(m, p, name, "yield_stress", ys)
            ca = kc = None
            if m.get("plastic") is not None:
                pp = _join(p, "plastic")
                pl = c.mapping(m["plastic"], pp, "a mapping {ca_hat: ..., kc_hat: ...}")
                c.keys(pl, pp, ("ca_hat", "kc_hat"), ("ca_hat",))
                ca = c.number(pl, "ca_hat", pp, gt=0.0)
                kc = c.number(pl, "kc_hat", pp, 0.0, ge=0.0)
            kn = c.number(m, "normal_stiffness", p, None, gt=0.0, hint="N/m")
            self.require(m, p, name, "normal_stiffness", kn)
            kt = c.number(m, "tangential_stiffness", p, None, gt=0.0, hint="N/m")
            rf = c.number(m, "rolling_friction", p, 0.0, ge=0.0)
            c.text(m, "comment", p, None)
            c.text(m, "source", p, None)
            out[name] = Material(name=name, index=len(out), youngs_modulus=E, poisson_ratio=nu, density=rho,
                                 friction=fr, restitution=e, yield_stress=ys, ca_hat=ca, kc_hat=kc,
                                 normal_stiffness=kn, tangential_stiffness=kt, rolling_friction=rf)
        return out

    def require(self, m: dict, p: str, name: str, key: str, value) -> None:
        """Fail when the contact model's laws need ``key`` (epdem.kernels.laws: required_keys) and the
        material does not give it."""
        hint = registry.required_keys(self.model).get(key)
        if value is None and hint is not None:
            self.c.fail(p, f"missing required key {key!r} for material {name!r}: "
                        f"contact_model {self.model!r} needs it", hint)

    # ------------------------------------------------------------------
    def parse_pairs(self, d: dict, materials: dict) -> dict[frozenset, PairProps]:
        c = self.c
        out: dict[frozenset, PairProps] = {}
        where: dict[frozenset, str] = {}
        if d.get("pairs") is None:
            return out
        for i, item in enumerate(c.items(d["pairs"], "pairs", "a list of {materials: [a, b], friction: ...}")):
            p = f"pairs.{i}"
            item = c.mapping(item, p, "a mapping {materials: [a, b], friction: ...}")
            c.keys(item, p, PAIR_KEYS, ("materials", "friction"))
            names = item["materials"]
            if not isinstance(names, list) or len(names) != 2:
                c.fail(_join(p, "materials"), f"expected a list of 2 material names (got {_describe(names)})",
                       "e.g. materials: [glass, steel]")
            a = _material_ref(c, names[0], _join(p, "materials.0"), materials, True)
            b = _material_ref(c, names[1], _join(p, "materials.1"), materials, True)
            if a == RIGID and b == RIGID:
                c.fail(_join(p, "materials"), "a pair of two rigid materials never touches", "remove this entry")
            key = frozenset((a, b))
            if key in out:
                c.fail(_join(p, "materials"), f"duplicate entry for materials {a!r} and {b!r} "
                       f"(already given in {where[key]})", "merge the two entries")
            fr = c.number(item, "friction", p, ge=0.0)
            e = c.number(item, "restitution", p, None, gt=0.0, le=1.0)
            rf = c.number(item, "rolling_friction", p, None, ge=0.0)
            out[key] = PairProps(materials=(a, b), friction=fr, restitution=e, rolling_friction=rf)
            where[key] = p
        return out

    # ------------------------------------------------------------------
    def parse_particle_items(self, d: dict, materials: dict) -> list[_Block]:
        c = self.c
        items = c.items(d["particles"], "particles", "a list of particles, generators or files", nonempty=True)
        blocks = []
        for i, item in enumerate(items):
            p = f"particles.{i}"
            item = c.mapping(item, p, "a mapping (a particle, a generator or a file)")
            kinds = [k for k in ("position", "generate", "file") if item.get(k) is not None]
            if not kinds:
                c.fail(p, "each item needs one of 'position' (one particle), 'generate' (a generator) "
                       "or 'file' (a particle file)", "see docs/scenes.md")
            if len(kinds) > 1:
                c.fail(p, f"give only one of 'position', 'generate' or 'file' (found {' and '.join(kinds)})",
                       "split it into separate list items")
            kind = {"position": "explicit", "generate": "generate", "file": "file"}[kinds[0]]
            b = _Block(i, kind, p)
            if kind == "explicit":
                c.keys(item, p, EXPLICIT_KEYS, ("position", "radius", "material"))
                b.position = np.asarray([c.vec3(item, "position", p)], dtype=np.float64)
                b.radius = np.asarray([c.number(item, "radius", p, gt=0.0, hint="m")])
                b.angular_velocity = c.vec3(item, "angular_velocity", p, (0.0, 0.0, 0.0))
            elif kind == "generate":
                c.keys(item, p, GENERATOR_KEYS, ("generate", "count", "material", "radius", "region"))
                b.gen = self.parse_generator(item, p)
            else:
                c.keys(item, p, FILE_KEYS, ("file", "material"))
                fname = c.text(item, "file", p)
                fpath = Path(fname)
                if not fpath.is_absolute():
                    fpath = self.base_dir / fpath
                if not fpath.is_file():
                    c.fail(_join(p, "file"), f"particle file not found: {fpath}",
                           "paths are relative to the scene file's folder" if not Path(fname).is_absolute()
                           else "check the path")
                try:
                    pos, rad, lines = generators.read_particle_file_lines(fpath)
                except UserError as exc:
                    c.fail(_join(p, "file"), str(exc))
                b.position, b.radius, b.lines, b.file_name = pos, rad, lines, fname
                b.overlap_tolerance = c.number(item, "overlap_tolerance", p, None, ge=0.0, lt=0.5,
                                               hint="a fraction of the smaller radius, e.g. 0.03")
            b.material = _material_ref(c, item.get("material"), _join(p, "material"), materials, False)
            b.velocity = c.vec3(item, "velocity", p, (0.0, 0.0, 0.0))
            b.frozen = c.boolean(item, "frozen", p, False)
            blocks.append(b)
        return blocks

    def parse_generator(self, item: dict, p: str) -> dict:
        c = self.c
        kind = c.choice(item, "generate", p, generators.REGION_KINDS)
        count = c.integer(item, "count", p, ge=1)
        seed = c.integer(item, "seed", p, 0, ge=0)
        radius = self.parse_radius(item["radius"], _join(p, "radius"))
        rp = _join(p, "region")
        reg = c.mapping(item["region"], rp, f"a mapping with {', '.join(REGION_KEYS[kind])}")
        c.keys(reg, rp, REGION_KEYS[kind], REGION_KEYS[kind])
        region: dict[str, Any] = {}
        if kind == "box":
            region["min"] = c.vec3(reg, "min", rp)
            region["max"] = c.vec3(reg, "max", rp)
            for ax, a, b in zip("xyz", region["min"], region["max"]):
                if not a < b:
                    c.fail(_join(rp, "max"), f"must be greater than min in every component "
                           f"({ax}: max {b!r} <= min {a!r})")
        else:
            region.update(self.axisymmetric(reg, rp, kind))
        pour = None
        if item.get("pour") is not None:
            pp = _join(p, "pour")
            pr = c.mapping(item["pour"], pp, "a mapping {rate: particles per s, start: s}")
            c.keys(pr, pp, POUR_KEYS, ("rate",), {"rate": "particles per second entering the inlet"})
            rate = c.number(pr, "rate", pp, gt=0.0, hint="particles per s")
            start = c.number(pr, "start", pp, 0.0, ge=0.0, hint="s")
            if start >= self.duration:
                c.fail(_join(pp, "start"), f"the pour starts at {start!r} s, after the run ends "
                       f"(duration {self.duration!r} s)", "start it earlier or lengthen duration")
            if c.boolean(item, "frozen", p, False):
                c.fail(_join(p, "frozen"), "a poured generator cannot be frozen", "remove frozen or pour")
            pour = {"rate": rate, "start": start}
        return {"kind": kind, "count": count, "seed": seed, "radius": radius, "region": region, "pour": pour}

    def parse_radius(self, v: Any, p: str) -> dict:
        c = self.c
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return {"distribution": "mono", "value": c.check_number(v, p, gt=0.0, hint="m")}
        if not isinstance(v, dict):
            c.fail(p, f"expected a radius in m or a distribution mapping (got {_describe(v)})",
                   "e.g. radius: 0.001 or radius: {distribution: uniform, min: 0.0008, max: 0.0012}")
        dist = c.choice(v, "distribution", p, generators.DISTRIBUTIONS, "mono")
        c.keys(v, p, ("distribution",) + DIST_KEYS[dist], DIST_REQUIRED[dist])
        out: dict[str, Any] = {"distribution": dist}
        if dist == "mono":
            out["value"] = c.number(v, "value", p, gt=0.0, hint="m")
            return out
        if dist == "uniform":
            out["min"] = c.number(v, "min", p, gt=0.0, hint="m")
            out["max"] = c.number(v, "max", p, gt=0.0, hint="m")
        else:
            centre_key, spread_key = ("mean", "std") if dist == "normal" else ("median", "sigma")
            centre = c.number(v, centre_key, p, gt=0.0, hint="m")
            out[centre_key] = centre
            out[spread_key] = c.number(v, spread_key, p, ge=0.0,
                                       hint="m" if dist == "normal" else "standard deviation of ln r")
            out["min"] = c.number(v, "min", p, centre / 2.0, gt=0.0, hint="m")
            out["max"] = c.number(v, "max", p, 2.0 * centre, gt=0.0, hint="m")
        if not out["min"] <= out["max"]:
            c.fail(_join(p, "max"), f"must be >= min (got max {out['max']!r} < min {out['min']!r})",
                   "the defaults for normal/lognormal are centre/2 and 2 x centre")
        if dist != "uniform":
            mass = generators.truncated_mass(out)
            if mass < 1e-4:
                c.fail(p, f"the {dist} distribution keeps only {100 * mass:.2g}% of its samples inside "
                       f"[min, max] = [{out['min']!r}, {out['max']!r}]",
                       "move min/max towards the centre or widen the distribution")
        return out

    # ------------------------------------------------------------------
    def parse_walls(self, d: dict, materials: dict) -> list[WallSpec]:
        c = self.c
        if d.get("walls") is None:
            return []
        out: list[WallSpec] = []
        where: dict[str, str] = {}
        types = wall_types.names()
        for i, w in enumerate(c.items(d["walls"], "walls", "a list of walls")):
            p = f"walls.{i}"
            w = c.mapping(w, p, "a mapping {type: " + "|".join(types) + ", ...}")
            if w.get("type") is None:
                c.fail(p, "missing required key 'type'", "one of: " + ", ".join(types))
            wtype = c.choice(w, "type", p, types)
            kind = wall_types.wall_type(wtype)
            c.keys(w, p, WALL_COMMON + kind.keys)
            name = c.text(w, "name", p, f"wall{i}")
            if name in where:
                c.fail(_join(p, "name"), f"duplicate wall name {name!r} (also used by {where[name]})",
                       "wall names must be unique")
            where[name] = p
            mat = _material_ref(c, RIGID if w.get("material") is None else w["material"], _join(p, "material"),
                                materials, True)
            remove_at = c.number(w, "remove_at", p, None, ge=0.0, hint="time in s")
            velocity = c.vec3(w, "velocity", p, (0.0, 0.0, 0.0))
            geom = kind.parse(self, w, p)
            out.append(WallSpec(type=wtype, name=name, material=mat, remove_at=remove_at,
                                velocity=velocity, geometry=geom))
        return out

    def axisymmetric(self, m: dict, p: str, kind: str) -> dict:
        """Geometry of a cylinder (point, axis, radius, length) or a cone/frustum (point, axis,
        radius_bottom, radius_top, height), shared by generator regions and walls."""
        c = self.c
        g = {"point": c.vec3(m, "point", p), "axis": self.direction(m, "axis", p)}
        if kind == "cylinder":
            g["radius"] = c.number(m, "radius", p, gt=0.0, hint="m")
            g["length"] = c.number(m, "length", p, gt=0.0, hint="m")
        else:
            g["radius_bottom"] = c.number(m, "radius_bottom", p, ge=0.0, hint="outlet radius in m")
            g["radius_top"] = c.number(m, "radius_top", p, gt=0.0, hint="m")
            g["height"] = c.number(m, "height", p, gt=0.0, hint="m")
        return g

    def direction(self, m: dict, key: str, p: str) -> tuple[float, float, float]:
        """A non-zero vector, normalised: a normal or an axis."""
        return tuple(float(x) for x in unit(self.c.vec3(m, key, p, nonzero=True)))

    def size2(self, w: dict, p: str) -> tuple[float, float]:
        c = self.c
        if w.get("size") is None:
            c.fail(p, "missing required key 'size'", "size: [a, b] in m, along u and along normal x u")
        a, b = c.check_vec(w["size"], _join(p, "size"), 2)
        if not (a > 0 and b > 0):
            c.fail(_join(p, "size"), f"both sides must be > 0 (got [{a!r}, {b!r}])")
        return (a, b)

    def in_plane(self, w: dict, p: str, normal: tuple) -> tuple[tuple, tuple]:
        c = self.c
        u = np.asarray(c.vec3(w, "u", p, nonzero=True, hint="in-plane edge direction [x, y, z]"))
        n = np.asarray(normal)
        uu = u - np.dot(u, n) * n
        if np.linalg.norm(uu) <= 1e-9 * np.linalg.norm(u):
            c.fail(_join(p, "u"), "must not be parallel to the normal", "give a direction in the wall's plane")
        uu /= np.linalg.norm(uu)
        v = np.cross(n, uu)
        return tuple(float(x) for x in uu), tuple(float(x) for x in v)

    # ------------------------------------------------------------------
    def check_pairs_needed(self, d: dict, blocks: list[_Block], walls: list[WallSpec],
                           pairs: dict[frozenset, PairProps]) -> None:
        c = self.c
        used_set = {b.material for b in blocks}
        used = [m for m in self.materials if m in used_set]
        where = "pairs" if d.get("pairs") is not None else "particles"
        for a, b in combinations(used, 2):
            if frozenset((a, b)) not in pairs:
                c.fail(where, f"no pairs entry for materials {a!r} and {b!r}, which are both used by particles",
                       f"add under pairs: - {{materials: [{a}, {b}], friction: 0.3}}")
        for i, w in enumerate(walls):
            if w.material == RIGID:
                continue
            for m in used:
                if m != w.material and frozenset((m, w.material)) not in pairs:
                    c.fail(f"walls.{i}.material",
                           f"no pairs entry for materials {m!r} (particles) and {w.material!r} (wall {w.name!r})",
                           f"add under pairs: - {{materials: [{m}, {w.material}], friction: 0.3}}, "
                           "or use material: rigid")

    # ------------------------------------------------------------------
    def parse_stages(self, d: dict, walls: list[WallSpec]) -> list[StageSpec]:
        c = self.c
        if d.get("stages") is None:
            return [StageSpec(name="main", duration=self.duration)]
        items = c.items(d["stages"], "stages", "a list of stages", nonempty=True)
        names = [w.name for w in walls]
        out: list[StageSpec] = []
        seen: dict[str, str] = {}
        for i, st in enumerate(items):
            p = f"stages.{i}"
            st = c.mapping(st, p, "a mapping {name, duration or until, remove_walls}")
            c.keys(st, p, STAGE_KEYS)
            name = c.text(st, "name", p, f"stage{i}")
            if name in seen:
                c.fail(_join(p, "name"), f"duplicate stage name {name!r} (also used by {seen[name]})",
                       "stage names must be unique")
            seen[name] = p
            dur = c.number(st, "duration", p, None, gt=0.0, hint="s")
            ke = mt = None
            if st.get("until") is not None:
                up = _join(p, "until")
                until = c.mapping(st["until"], up, "a mapping {kinetic_energy_below: J, max_time: s}")
                c.keys(until, up, UNTIL_KEYS, ("kinetic_energy_below",),
                       {"kinetic_energy_below": "total kinetic energy in J that ends the stage"})
                ke = c.number(until, "kinetic_energy_below", up, gt=0.0, hint="J (total)")
                mt = c.number(until, "max_time", up, None, gt=0.0, hint="s")
                if dur is not None:
                    c.fail(p, "give either duration or until, not both",
                           "use until.max_time to cap a stage that waits for the kinetic energy")
            elif dur is None:
                c.fail(p, "a stage needs duration or until",
                       "e.g. duration: 0.5 or until: {kinetic_energy_below: 1e-6, max_time: 2}")
            rw: list[str] = []
            if st.get("remove_walls") is not None:
                rp = _join(p, "remove_walls")
                for k, wn in enumerate(c.items(st["remove_walls"], rp, "a list of wall names")):
                    rw.append(c.check_wall_name(wn, f"{rp}.{k}", names))
            out.append(StageSpec(name=name, duration=dur, kinetic_energy_below=ke, max_time=mt,
                                 remove_walls=tuple(rw)))
        return out

    # ------------------------------------------------------------------
    def build_particles(self, blocks: list[_Block]) -> None:
        """Run the generators: after all explicit/file particles are known, in
        list order, each avoiding every particle placed before it."""
        fixed = [b for b in blocks if b.kind != "generate"]
        apos = [b.position for b in fixed]
        arad = [b.radius for b in fixed]
        for b in blocks:
            if b.kind != "generate":
                continue
            g = b.gen
            if g["pour"] is not None:  # radii now, positions when they enter (epdem.runner)
                try:
                    b.radius = generators.pour_radii(g["kind"], g["region"], g["count"], g["radius"], g["seed"])
                except UserError as exc:
                    self.c.fail(_join(b.path, "region"), str(exc))
                b.position = np.repeat(generators.region_centre(g["kind"], g["region"])[None, :], g["count"], axis=0)
                continue
            avoid = (np.concatenate(apos), np.concatenate(arad)) if apos else None
            try:
                pos, rad = generators.fill_region(g["kind"], g["region"], g["count"], g["radius"],
                                                  seed=g["seed"], avoid=avoid)
            except UserError as exc:
                self.c.fail(b.path, str(exc))
            b.position, b.radius = pos, rad
            apos.append(pos)
            arad.append(rad)

    # ------------------------------------------------------------------
    def parse_report(self, d: dict, walls: list[WallSpec]) -> dict | None:
        """`report` (docs/scenes.md): {type: hopper} with the Beverloo estimate's orifice wall and
        constants, or {type: chute} with the flow axis; checked here, as it is used after the run."""
        c = self.c
        r = d.get("report")
        if r is None:
            return None
        r = c.mapping(r, "report", "a mapping, e.g. {type: hopper, orifice_wall: gate} or {type: chute}")
        kind = c.choice(r, "type", "report", REPORT_KEYS)
        c.keys(r, "report", ("type",) + REPORT_KEYS[kind])
        out = dict(type=kind)
        if kind == "chute":
            out["flow_axis"] = c.integer(r, "flow_axis", "report", 0, ge=0, hint="0, 1 or 2 (x, y, z)")
            if out["flow_axis"] > 2:
                c.fail("report.flow_axis", f"must be 0, 1 or 2 (got {out['flow_axis']})", "x = 0, y = 1, z = 2")
        else:
            wall = c.text(r, "orifice_wall", "report", None)
            if wall is not None:
                out["orifice_wall"] = c.check_wall_name(wall, "report.orifice_wall", [w.name for w in walls])
            for key, default in (("bulk_density_fraction", 0.6), ("beverloo_c", 0.58), ("beverloo_k", 1.5)):
                out[key] = c.number(r, key, "report", default, gt=0.0)
        return out

    def parse_record(self, d: dict, duration: float, walls: list[WallSpec]) -> RecordSpec:
        c = self.c
        r = d.get("record")
        r = {} if r is None else c.mapping(r, "record", "a mapping {every, color_by, track_contacts, ...}")
        c.keys(r, "record", RECORD_KEYS)
        enabled = c.boolean(r, "enabled", "record", True)
        every = c.number(r, "every", "record", duration / 100.0, gt=0.0, hint="s between frames")
        if every > duration:
            c.fail("record.every", f"is longer than duration ({every!r} s > {duration!r} s)",
                   "record at least once during the run")
        color_by = c.choice(r, "color_by", "record", COLOR_BY, "speed")
        path = c.text(r, "path", "record", None)
        tc = r.get("track_contacts")
        mode, first, tpairs = "none", None, []
        tp = "record.track_contacts"
        if tc is None or tc == "none":
            pass
        elif isinstance(tc, dict):
            c.keys(tc, tp, ("first_yielding", "pairs"))
            if len(tc) != 1:
                c.fail(tp, "give exactly one of first_yielding or pairs",
                       "e.g. track_contacts: {first_yielding: 5}")
            if "first_yielding" in tc:
                mode = "first_yielding"
                first = c.integer(tc, "first_yielding", tp, ge=1, hint="number of contacts to follow")
            else:
                mode = "pairs"
                n = self.n_total
                names = [w.name for w in walls]
                pp = _join(tp, "pairs")
                for k, pr in enumerate(c.items(tc["pairs"], pp, "a list of [i, j] or [i, wallname]",
                                               nonempty=True)):
                    q = f"{pp}.{k}"
                    if not isinstance(pr, list) or len(pr) != 2:
                        c.fail(q, f"expected [i, j] (two particle ids) or [i, wallname] (got {_describe(pr)})")
                    i = c.check_integer(pr[0], f"{q}.0", ge=0)
                    if i >= n:
                        c.fail(f"{q}.0", f"particle id {i} does not exist", f"ids are 0..{n - 1}")
                    j = pr[1]
                    if isinstance(j, str):
                        c.check_wall_name(j, f"{q}.1", names)
                    else:
                        j = c.check_integer(j, f"{q}.1", ge=0, hint="a particle id or a wall name")
                        if j >= n:
                            c.fail(f"{q}.1", f"particle id {j} does not exist", f"ids are 0..{n - 1}")
                        if j == i:
                            c.fail(q, f"a particle cannot touch itself (both ids are {i})")
                    tpairs.append((i, j))
        else:
            c.fail(tp, f"expected none, {{first_yielding: k}} or {{pairs: [[i, j], ...]}} (got {_describe(tc)})")
        return RecordSpec(enabled=enabled, every=every, color_by=color_by, track_contacts=mode,
                          first_yielding=first, track_pairs=tuple(tpairs), path=path)

    @property
    def n_total(self) -> int:
        return int(sum(b.gen["count"] if b.kind == "generate" else len(b.radius) for b in self.blocks))

    # ------------------------------------------------------------------
    def check_particles(self, blocks: list[_Block], walls: list[WallSpec]) -> ParticleArrays:
        """Check the particles of every item together (centres in the domain, periodic lengths,
        plane walls, overlaps) and assemble them into one set of arrays."""
        pos = np.concatenate([b.position for b in blocks])
        rad = np.concatenate([b.radius for b in blocks])
        ix = _ParticleIndex(blocks)
        self.check_inside_domain(pos, ix)
        self.check_periodic_lengths(float(rad.max()))
        self.check_one_sided_walls(pos, walls, ix)
        self.check_overlaps(pos, rad, ix)
        return self.assemble_particles(pos, rad, ix)

    def check_inside_domain(self, pos: np.ndarray, ix: _ParticleIndex) -> None:
        """Every centre inside the domain box."""
        dmin, dmax = np.asarray(self.dmin), np.asarray(self.dmax)
        bad = np.flatnonzero(np.any((pos < dmin) | (pos > dmax), axis=1))
        if bad.size:
            pid = int(bad[0])
            ax = int(np.flatnonzero((pos[pid] < dmin) | (pos[pid] > dmax))[0])
            v = float(pos[pid, ax])
            side, lim = ("<", dmin[ax]) if v < dmin[ax] else (">", dmax[ax])
            corner = "min" if side == "<" else "max"
            self.c.fail(ix.where_key(pid), ix.subject(pid, "is outside the domain") +
                        f" ({'xyz'[ax]} = {v!r} {side} domain.{corner} {'xyz'[ax]} = {float(lim)!r})",
                        "move the particle or enlarge domain")

    def check_periodic_lengths(self, rmax: float) -> None:
        """A periodic axis must hold three neighbour-search cells of 2.4 r_max (2 r_max + the
        0.4 r_max skin), so that the 27 cells around a particle are distinct images."""
        dmin, dmax = np.asarray(self.dmin), np.asarray(self.dmax)
        for ax in range(3):
            if self.periodic[ax] and not (dmax[ax] - dmin[ax]) >= PERIODIC_MIN_RADII * rmax:
                self.c.fail("domain.periodic", f"periodic {'xyz'[ax]} length {float(dmax[ax] - dmin[ax])!r} m must be "
                            f">= {PERIODIC_MIN_RADII:g} x the largest radius ({PERIODIC_MIN_RADII * rmax!r} m)",
                            "enlarge the domain along that axis")

    def check_one_sided_walls(self, pos: np.ndarray, walls: list[WallSpec], ix: _ParticleIndex) -> None:
        """No centre behind a one-sided wall (a plane)."""
        for w in walls:
            if not wall_types.wall_type(w.type).one_sided:
                continue
            n = np.asarray(w.geometry["normal"])
            s = (pos - np.asarray(w.geometry["point"])) @ n
            bad = np.flatnonzero(s < 0.0)
            if bad.size:
                pid = int(bad[0])
                self.c.fail(ix.where_key(pid),
                            ix.subject(pid, f"is {float(-s[pid]):.3g} m behind {w.type} wall {w.name!r}"),
                            "particles live on the side the wall normal points to; move them or flip the normal")

    def check_overlaps(self, pos: np.ndarray, rad: np.ndarray, ix: _ParticleIndex) -> None:
        """No two particles overlap, except two frozen ones, a poured one (placed clear of the
        others when it enters) and the overlaps a file item tolerates (_tolerated)."""
        pairs = generators.find_overlaps(pos, rad)
        if len(pairs):
            pairs = pairs[(ix.poured[pairs[:, 0]] < 0) & (ix.poured[pairs[:, 1]] < 0)]
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            keep = ~(ix.frozen[i] & ix.frozen[j]) & ~_tolerated(pos, rad, ix, i, j)
            pairs = pairs[keep]
        if len(pairs):
            a, b = int(pairs[0, 0]), int(pairs[0, 1])
            dist = float(np.linalg.norm(pos[a] - pos[b]))
            self.c.fail(ix.blocks[ix.item[b]].path,
                        ix.subject(b, f"overlaps {ix.who(a)}", default="") +
                        f": centre distance {dist:.4g} m < sum of radii {float(rad[a] + rad[b]):.4g} m",
                        "move them apart or make them smaller")

    def assemble_particles(self, pos: np.ndarray, rad: np.ndarray, ix: _ParticleIndex) -> ParticleArrays:
        """The checked particles as one set of arrays; the pouring items' PourSpecs in self.pours."""
        blocks = ix.blocks
        n = len(rad)
        vel = np.empty((n, 3))
        ang = np.empty((n, 3))
        mi = np.empty(n, dtype=np.int32)
        names = list(self.materials)
        for b, o, s in zip(blocks, ix.offset, ix.sizes):
            vel[o:o + s] = b.velocity
            ang[o:o + s] = b.angular_velocity
            mi[o:o + s] = names.index(b.material)
        self.pours = tuple(PourSpec(item=b.path, kind=b.gen["kind"], region=b.gen["region"], rate=b.gen["pour"]["rate"],
                                    start=b.gen["pour"]["start"], velocity=tuple(b.velocity), seed=b.gen["seed"],
                                    ids=np.flatnonzero(ix.item == b.index).astype(np.int64)) for b in ix.pouring)
        return ParticleArrays(position=np.ascontiguousarray(pos, dtype=np.float64), velocity=vel,
                              angular_velocity=ang, radius=np.ascontiguousarray(rad, dtype=np.float64),
                              material_index=mi, frozen=ix.frozen, poured=ix.poured)
