"""TOML deck -> validated, resolved configuration (INTERFACE.md section 3).

``load_deck(path_or_dict)`` returns a :class:`Deck` or raises :class:`DeckError`, whose
``str()`` is one line ``"<file>: <key>: <message>"`` naming the offending key as a
dotted/indexed path (``bodies[1].shape.radius``, ``materials.my_alloy.eos.c0``).

The :class:`Deck` mirrors the TOML: attribute names are the TOML key names
(``deck.time.end``, ``deck.sph.viscosity.alpha``, ``deck.bodies[0].shape.radius``), with
every default filled in. After loading:

- every body has a ``name`` (default ``"body<i>"``, i = its 0-based index) and a
  ``velocity`` with ``dimension`` components (default zeros);
- ``strength`` is always a model with a ``type`` (``"none"`` for hydrodynamic);
- ``deck.materials`` holds the deck's own ``[materials.NAME]`` tables *and* every library
  material a body uses, expanded under the name the body uses (so the deck is
  self-contained and :meth:`Deck.resolved_dict` round-trips);
- ``output.times`` is sorted, without duplicates.

All quantities SI. No physics here; checks that need geometry (overlapping bodies, a
body outside the kept side of every boundary) belong to setup.
"""

import copy
import difflib
import math
import numbers
import os
import re
import tomllib
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from . import materials as _library

__all__ = ["DeckError", "Deck", "load_deck", "describe", "format_key"]

KERNELS = ("cubic_spline", "quintic_spline", "gaussian")
DENSITY_METHODS = ("continuity", "summation")
NEIGHBOR_SEARCHES = ("auto", "amr", "amr_loose", "uniform", "brute")
BACKENDS = ("cpu", "cuda")
PAIR_LOOPS = ("gather", "symmetric", "scalar")
GEOMETRIES = ("cartesian", "axisymmetric")
VISCOSITY_SWITCHES = ("none", "balsara", "cullen_dehnen")
SHAPE_TYPES = ("box", "sphere", "cylinder")
EOS_TYPES = ("ideal_gas", "mie_gruneisen", "jwl", "tillotson")
STRENGTH_TYPES = ("none", "elastic", "von_mises", "johnson_cook")
FAILURE_TYPES = ("spall", "johnson_cook", "grady_kipp")
BOUNDARY_TYPES = ("symmetry", "wall")
AXES = ("x", "y", "z")
SIDES = ("positive", "negative")


# ----------------------------------------------------------------------------- errors


class DeckError(Exception):
    """An invalid deck: ``file`` (str or None), ``key`` (dotted path), ``message``.

    ``str(err)`` is one line: ``"<file>: <key>: <message>"`` (``<deck>`` for a dict).
    """

    def __init__(self, file: str | os.PathLike | None, key: str, message: str):
        file = None if file is None else os.fspath(file)
        message = " ".join(str(message).splitlines())
        super().__init__(file, key, message)
        self.file = file
        self.key = key
        self.message = message

    def __str__(self) -> str:
        return f"{self.file if self.file is not None else '<deck>'}: {self.key}: {self.message}"


def _fail(message: str, *subloc: str | int) -> PydanticCustomError:
    """A validation error; ``subloc`` extends the location where it is raised."""
    return PydanticCustomError("deck", "{message}", {"message": message, "subloc": subloc})


def _num(x: float) -> str:
    return f"{x:.10g}"


def _got(v: Any) -> str:
    """Describe a wrong value for a message: 'string "1e-3"', 'a table', ..."""
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"string {v!r}"
    if isinstance(v, numbers.Integral):
        return f"integer {v}"
    if isinstance(v, numbers.Real):
        return f"number {_num(float(v))}"
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, list | tuple):
        return f"an array of {len(v)}"
    if v is None:
        return "nothing"
    return f"a {type(v).__name__}"


def _vec(v: list[float]) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _did_you_mean(word: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def format_key(loc: tuple | list) -> str:
    """('bodies', 1, 'shape', 'radius') -> 'bodies[1].shape.radius' (TOML quoting)."""
    out = ""
    for el in loc:
        if isinstance(el, int):
            out += f"[{el}]"
        else:
            s = str(el)
            if not _BARE_KEY.fullmatch(s):
                s = '"' + s.replace('"', '\\"') + '"'
            out += ("." if out else "") + s
    return out


# ------------------------------------------------------------------ scalar value types


def _real(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise _fail(f"must be a number, got {_got(v)}")
    f = float(v)
    if not math.isfinite(f):
        raise _fail(f"must be a finite number, got {f}")
    return f


def _int(v: Any) -> int:
    if isinstance(v, numbers.Real) and not isinstance(v, bool | numbers.Integral):
        if math.isfinite(v) and float(v).is_integer():  # 4.0 is fine for 4
            return int(v)
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise _fail(f"must be an integer, got {_got(v)}")
    return int(v)


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise _fail(f"must be true or false, got {_got(v)}")
    return v


def _str(v: Any) -> str:
    if not isinstance(v, str):
        raise _fail(f"must be a string, got {_got(v)}")
    if not v.strip():
        raise _fail("must not be empty")
    return v


def _text(v: Any) -> str:
    if not isinstance(v, str):
        raise _fail(f"must be a string, got {_got(v)}")
    return v


def _bound(op: str, limit: float) -> AfterValidator:
    tests = {
        ">": lambda v: v > limit,
        ">=": lambda v: v >= limit,
        "<": lambda v: v < limit,
        "<=": lambda v: v <= limit,
    }
    test = tests[op]

    def check(v: float) -> float:
        if not test(v):
            raise _fail(f"must be {op} {_num(limit)}, got {_num(v)}")
        return v

    return AfterValidator(check)


def _choice(what: str, names: tuple[str, ...]) -> BeforeValidator:
    def check(v: Any) -> str:
        if not isinstance(v, str):
            raise _fail(f"must be a string (one of {', '.join(names)}), got {_got(v)}")
        if v not in names:
            raise _fail(f"unknown {what} {v!r}{_did_you_mean(v, names)}; known: {', '.join(names)}")
        return v

    return BeforeValidator(check)


def _vector(v: Any) -> list:
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):  # numpy arrays
        v = v.tolist()
    if isinstance(v, tuple):
        v = list(v)
    if not isinstance(v, list):
        raise _fail(f"must be an array of numbers, got {_got(v)}")
    return v


def _three(v: list[float]) -> list[float]:
    if len(v) != 3:
        raise _fail(f"must have 3 components, got {len(v)}")
    return v


def _nonzero(v: list[float]) -> list[float]:
    if not any(x != 0.0 for x in v):
        raise _fail("must not be the zero vector")
    return v


def _array_of_tables(name: str) -> BeforeValidator:
    def check(v: Any) -> list:
        if isinstance(v, tuple):
            v = list(v)
        if isinstance(v, Mapping):
            raise _fail(f"must be an array of tables ([[{name}]]), got a single table ([{name}])")
        if not isinstance(v, list):
            raise _fail(f"must be an array of tables ([[{name}]]), got {_got(v)}")
        return v

    return BeforeValidator(check)


def _tagged(what: str, names: tuple[str, ...], allow_none_string: bool = False) -> BeforeValidator:
    """Check the ``type`` key of a tagged table before pydantic dispatches on it."""

    def check(v: Any) -> Any:
        if allow_none_string and isinstance(v, str):
            if v == "none":
                return {"type": "none"}
            raise _fail(
                f"must be \"none\" or a table with a 'type' ({', '.join(names)}), got {_got(v)}"
            )
        if not isinstance(v, Mapping):
            raise _fail(f"must be a table with a 'type' ({', '.join(names)}), got {_got(v)}")
        if "type" not in v:
            raise _fail(
                f"required key is missing (the {what} type: one of {', '.join(names)})", "type"
            )
        tag = v["type"]
        if not isinstance(tag, str):
            raise _fail(f"must be a string (one of {', '.join(names)}), got {_got(tag)}", "type")
        if tag not in names:
            raise _fail(
                f"unknown {what} type {tag!r}{_did_you_mean(tag, names)}; known: {', '.join(names)}",
                "type",
            )
        return v

    return BeforeValidator(check)


Real = Annotated[float, BeforeValidator(_real)]
Positive = Annotated[float, BeforeValidator(_real), _bound(">", 0.0)]
NonNegative = Annotated[float, BeforeValidator(_real), _bound(">=", 0.0)]
NonPositive = Annotated[float, BeforeValidator(_real), _bound("<=", 0.0)]
Int = Annotated[int, BeforeValidator(_int)]
PositiveInt = Annotated[int, BeforeValidator(_int), _bound(">=", 1)]
Bool = Annotated[bool, BeforeValidator(_bool)]
Name = Annotated[str, BeforeValidator(_str)]
Text = Annotated[str, BeforeValidator(_text)]
Vector = Annotated[list[Real], BeforeValidator(_vector)]
Vector3 = Annotated[list[Real], BeforeValidator(_vector), AfterValidator(_three)]
Direction3 = Annotated[
    list[Real], BeforeValidator(_vector), AfterValidator(_three), AfterValidator(_nonzero)
]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ----------------------------------------------------------------------------- shapes


class Box(_Model):
    """Axis-aligned box ``min <= x <= max`` [m]."""

    type: Literal["box"]
    min: Vector
    max: Vector

    @model_validator(mode="after")
    def _not_empty(self) -> "Box":
        if len(self.max) != len(self.min):
            raise _fail(
                f"must have as many components as min ({len(self.min)}), got {len(self.max)}", "max"
            )
        if not all(a < b for a, b in zip(self.min, self.max)):
            raise _fail(
                f"must be > min in every component (zero-size box): min = {_vec(self.min)}, "
                f"max = {_vec(self.max)}",
                "max",
            )
        return self


class Sphere(_Model):
    """Sphere (a disk in 2D, a segment in 1D) [m]; hollow for inner_radius > 0."""

    type: Literal["sphere"]
    center: Vector
    radius: Positive
    inner_radius: NonNegative = 0.0

    @model_validator(mode="after")
    def _hollow(self) -> "Sphere":
        if self.inner_radius >= self.radius:
            raise _fail(
                f"must be < radius ({_num(self.radius)}), got {_num(self.inner_radius)}",
                "inner_radius",
            )
        return self


class Cylinder(_Model):
    """Cylinder (3D only) from base_center along axis (any direction) [m]."""

    type: Literal["cylinder"]
    base_center: Vector3
    axis: Direction3
    radius: Positive
    length: Positive
    inner_radius: NonNegative = 0.0

    @model_validator(mode="after")
    def _hollow(self) -> "Cylinder":
        if self.inner_radius >= self.radius:
            raise _fail(
                f"must be < radius ({_num(self.radius)}), got {_num(self.inner_radius)}",
                "inner_radius",
            )
        return self


Shape = Annotated[
    Union[Box, Sphere, Cylinder],  # noqa: UP007 (a discriminated union)
    Field(discriminator="type"),
    _tagged("shape", SHAPE_TYPES),
]


# -------------------------------------------------------------------------------- EOS


class IdealGas(_Model):
    """p = (gamma - 1) rho e."""

    type: Literal["ideal_gas"]
    gamma: Annotated[float, BeforeValidator(_real), _bound(">", 1.0)]


class MieGruneisen(_Model):
    """Mie-Gruneisen with a linear Us-up Hugoniot (Us = c0 + s up); s = 0 is linear bulk.

    ``pressure_min`` [Pa] (extension, optional): tension cut-off, <= 0.
    """

    type: Literal["mie_gruneisen"]
    c0: Positive
    s: NonNegative
    gamma0: NonNegative
    pressure_min: NonPositive | None = None


class JWL(_Model):
    """JWL detonation products; e0 [J/kg] is the detonation energy per unit mass."""

    type: Literal["jwl"]
    A: Positive
    B: NonNegative
    R1: Positive
    R2: Positive
    omega: Positive
    e0: Positive
    D_cj: Positive


class Tillotson(_Model):
    """Tillotson 1962 (Melosh 1989; Benz & Asphaug 1999): A, B [Pa]; E0, E_iv, E_cv [J/kg].

    ``rho0`` [kg/m^3] (optional) must equal the material's ``density``, which is the
    reference density. ``pressure_min`` [Pa] (extension, optional): tension cut-off, <= 0.
    """

    type: Literal["tillotson"]
    rho0: Positive | None = None
    A: Positive
    B: NonNegative
    E0: Positive
    E_iv: NonNegative
    E_cv: Positive
    a: NonNegative
    b: NonNegative
    alpha: NonNegative
    beta: NonNegative
    pressure_min: NonPositive | None = None

    @model_validator(mode="after")
    def _vaporisation_order(self) -> "Tillotson":
        if self.E_cv <= self.E_iv:
            raise _fail(
                f"must be > E_iv ({_num(self.E_iv)} J/kg), got {_num(self.E_cv)} J/kg", "E_cv"
            )
        return self


Eos = Annotated[
    Union[IdealGas, MieGruneisen, JWL, Tillotson],  # noqa: UP007
    Field(discriminator="type"),
    _tagged("eos", EOS_TYPES),
]


# --------------------------------------------------------------------------- strength


class NoStrength(_Model):
    type: Literal["none"]


class Elastic(_Model):
    type: Literal["elastic"]
    shear_modulus: NonNegative


class VonMises(_Model):
    type: Literal["von_mises"]
    shear_modulus: NonNegative
    yield_stress: NonNegative


class JohnsonCook(_Model):
    """Y = (A + B ep^n)(1 + C ln(epdot/epdot0))(1 - T*^m), Johnson & Cook 1983."""

    type: Literal["johnson_cook"]
    shear_modulus: NonNegative
    A: NonNegative
    B: NonNegative
    n: NonNegative
    C: NonNegative
    m: Positive
    reference_strain_rate: Positive = 1.0
    melt_temperature: Positive
    room_temperature: Positive = 293.0

    @model_validator(mode="after")
    def _melt_above_room(self) -> "JohnsonCook":
        if self.melt_temperature <= self.room_temperature:
            raise _fail(
                f"must be > room_temperature ({_num(self.room_temperature)} K), "
                f"got {_num(self.melt_temperature)} K",
                "melt_temperature",
            )
        return self


Strength = Annotated[
    Union[NoStrength, Elastic, VonMises, JohnsonCook],  # noqa: UP007
    Field(discriminator="type"),
    _tagged("strength", STRENGTH_TYPES, allow_none_string=True),
]


# ---------------------------------------------------------------------------- failure


class SpallFailure(_Model):
    """p < -strength [Pa] -> failed for good (the same as the key ``spall_strength``)."""

    type: Literal["spall"]
    strength: Positive


class JohnsonCookFailure(_Model):
    """eps_f = [D1 + D2 exp(D3 sigma*)][1 + D4 ln eps_dot*][1 + D5 T*] (Johnson & Cook 1985).

    The D's may be omitted for a material with ``base`` = a library metal that has sourced
    constants (they are filled in from the library); ``eps_dot0`` [1/s] defaults to the
    strength model's reference_strain_rate."""

    type: Literal["johnson_cook"]
    D1: Real | None = None
    D2: Real | None = None
    D3: Real | None = None
    D4: Real | None = None
    D5: Real | None = None
    eps_dot0: Positive | None = None


class GradyKippFailure(_Model):
    """Weibull flaws n(eps) = k eps^m (Benz & Asphaug 1994, 1995)."""

    type: Literal["grady_kipp"]
    weibull_k: Positive
    weibull_m: Positive
    seed: Annotated[int, BeforeValidator(_int), _bound(">=", 0)] = 0


Failure = Annotated[
    Union[SpallFailure, JohnsonCookFailure, GradyKippFailure],  # noqa: UP007
    Field(discriminator="type"),
    _tagged("failure", FAILURE_TYPES),
]


class Material(_Model):
    """A ``[materials.NAME]`` table: density [kg/m^3], specific_heat [J/(kg K)], ...

    ``base = "LIBRARY_NAME"`` (resolved before this model, see :func:`_apply_base`)."""

    density: Positive
    specific_heat: Positive | None = None
    eos: Eos
    strength: Strength = Field(default_factory=lambda: NoStrength(type="none"))
    # extension: tensile failure (hydro spall): a particle whose pressure falls below
    # -spall_strength [Pa] fails for good: no tension (p >= 0), no deviatoric stress;
    # beside a johnson_cook or grady_kipp failure it is their hydro tensile limit (whatever
    # the damage reached, as Radioss /FAIL/SPALLING combines it with Johnson-Cook)
    spall_strength: Positive | None = None
    # extension: failure model (impactsph.failure), damage in [0, 1]
    failure: Failure | None = None
    source: Text | None = None
    sources: dict[str, Text] | None = None

    @model_validator(mode="after")
    def _needs_specific_heat(self) -> "Material":
        if self.strength.type == "johnson_cook" and self.specific_heat is None:
            raise _fail(
                "required key is missing (johnson_cook thermal softening needs temperature, "
                "T from e / specific_heat)",
                "specific_heat",
            )
        rho0 = getattr(self.eos, "rho0", None)
        if rho0 is not None and abs(rho0 - self.density) > 1e-12 * self.density:
            raise _fail(
                f"must equal density ({_num(self.density)} kg/m^3; the reference density is the "
                f"material's density), got {_num(rho0)}",
                "eos",
                "rho0",
            )
        pmin = getattr(self.eos, "pressure_min", None)
        if self.spall_strength is not None and pmin is not None and pmin > -self.spall_strength:
            raise _fail(f"is never reached: eos.pressure_min = {_num(pmin)} Pa cuts the pressure "
                        f"above -spall_strength", "spall_strength")
        f = self.failure
        if f is None:
            return self
        if self.spall_strength is not None and f.type == "spall":
            # beside johnson_cook or grady_kipp, spall_strength is their hydro tensile limit
            raise _fail("give either a spall failure or spall_strength, not both", "failure")
        if f.type == "spall" and pmin is not None and pmin > -f.strength:
            raise _fail(f"is never reached: eos.pressure_min = {_num(pmin)} Pa cuts the pressure "
                        f"above -strength", "failure", "strength")
        if f.type == "johnson_cook":
            if self.strength.type not in ("von_mises", "johnson_cook"):
                raise _fail(f"johnson_cook failure accumulates plastic strain: needs a von_mises or "
                            f"johnson_cook strength model, the material has {self.strength.type!r}",
                            "failure", "type")
            for key in ("D1", "D2", "D3", "D4", "D5"):
                if getattr(f, key) is None:
                    with_constants = [n for n in _library.known_names()
                                      if _library.failure_constants(n, "johnson_cook")]
                    raise _fail("required key is missing (no library constants: give D1..D5, or "
                                f"base = one of {', '.join(with_constants)})", "failure", key)
        if f.type == "grady_kipp":
            if getattr(self.strength, "shear_modulus", 0.0) <= 0.0:
                raise _fail("grady_kipp needs Young's modulus: a strength model with a shear_modulus "
                            f"> 0, the material has {self.strength.type!r}", "failure", "type")
            if self.eos.type not in ("mie_gruneisen", "tillotson"):
                raise _fail("grady_kipp takes the bulk modulus of a mie_gruneisen (rho0 c0^2) or "
                            f"tillotson (A) eos, the material has {self.eos.type!r}", "failure", "type")
        return self


def _apply_base(name: str, table: Mapping) -> dict:
    """A deck material with ``base = "LIBRARY_NAME"``: the library material with every
    other key of the deck table overriding (a nested table such as eos, strength or
    failure replaces that table whole, INTERFACE.md section 7). A johnson_cook failure
    table without D's gets the library's constants for that metal. ``source``/``sources``
    describe the result (sources of overridden keys are dropped)."""
    base = table["base"]
    loc = ("materials", name, "base")
    if not isinstance(base, str):
        raise _fail(f"must be a library material name (a string), got {_got(base)}", *loc)
    canonical = _library.resolve_name(base)
    if canonical is None:
        suggestion = _library.suggest(base)
        hint = f" (did you mean {suggestion!r}?)" if suggestion else ""
        raise _fail(f"unknown library material {base!r}{hint}; known: "
                    f"{', '.join(_library.known_names())}", *loc)
    merged = _library.get_material(canonical)
    overrides = {k: copy.deepcopy(v) for k, v in table.items() if k != "base"}
    sources = merged.get("sources")
    if isinstance(sources, dict) and "sources" not in overrides:
        merged["sources"] = {k: v for k, v in sources.items() if k.split(".")[0] not in overrides}
    if "source" not in overrides:
        changed = f", deck overrides: {', '.join(overrides)}" if overrides else ""
        merged["source"] = f"library {canonical}: {merged.get('source', '')}{changed}"
    merged.update(overrides)
    failure = merged.get("failure")
    if isinstance(failure, Mapping) and failure.get("type") == "johnson_cook":
        consts = _library.failure_constants(canonical, "johnson_cook")
        if consts is not None:
            failure = dict(failure)
            filled = [k for k in ("D1", "D2", "D3", "D4", "D5") if k not in failure]
            for k in filled:
                failure[k] = consts[k]
            merged["failure"] = failure
            if filled and isinstance(merged.get("sources"), dict):
                for k in filled:
                    merged["sources"][f"failure.{k}"] = (
                        f"{consts['sources'].get(k, '')} [library {canonical}, {consts['status']}]")
    return merged


# ---------------------------------------------------------------------- deck sections


class Time(_Model):
    end: Positive
    cfl: Annotated[float, BeforeValidator(_real), _bound(">", 0.0), _bound("<=", 1.0)] = 0.3
    dt_min: Positive = 1e-15


class Viscosity(_Model):
    alpha: NonNegative = 1.0
    beta: NonNegative = 2.0
    # extension: Pi_ij times (f_i + f_j) / 2, f Balsara's (1995) or Cullen & Dehnen's
    # (2010) limiter (physics/viscosity_switch.py)
    switch: Annotated[Literal["none", "balsara", "cullen_dehnen"],
                      _choice("viscosity switch", VISCOSITY_SWITCHES)] = "none"


class ArtificialStress(_Model):
    epsilon: NonNegative = 0.3
    n: PositiveInt = 4


class Sph(_Model):
    kernel: Annotated[
        Literal["cubic_spline", "quintic_spline", "gaussian"], _choice("kernel", KERNELS)
    ] = "cubic_spline"
    h_over_dx: Positive = 1.3
    variable_h: Bool = True
    density: Annotated[
        Literal["continuity", "summation"], _choice("density method", DENSITY_METHODS)
    ] = "continuity"
    neighbor_search: Annotated[
        Literal["auto", "amr", "amr_loose", "uniform", "brute"],
        _choice("neighbor search", NEIGHBOR_SEARCHES),
    ] = "auto"
    xsph: Annotated[float, BeforeValidator(_real), _bound(">=", 0.0), _bound("<=", 1.0)] = 0.0
    viscosity: Viscosity = Field(default_factory=Viscosity)
    artificial_stress: ArtificialStress = Field(default_factory=ArtificialStress)
    neighbor_skin: NonNegative = 0.1
    # extension: the Verlet skin adapts between neighbor_skin and this (default
    # max(0.3, neighbor_skin)); equal to neighbor_skin: a fixed skin (engine.Solver.adapt_skin)
    neighbor_skin_max: NonNegative | None = None
    amr_alpha: Annotated[float, BeforeValidator(_real), _bound(">", 1.0)] = 1.5
    corrected_velocity_gradient: Bool = False
    corrected_kernel_gradient: Bool = False
    # extension: bounds on the variable h, as factors of each particle's reference h
    # (h_over_dx x spacing at the body's initial density); unbounded when left out
    h_min_factor: Annotated[float, BeforeValidator(_real), _bound(">", 0.0), _bound("<=", 1.0)] | None = None
    h_max_factor: Annotated[float, BeforeValidator(_real), _bound(">=", 1.0)] | None = None
    # extension: floor on the continuity density, as a factor of the reference density
    density_min_factor: Annotated[float, BeforeValidator(_real), _bound(">", 0.0), _bound("<", 1.0)] | None = None
    # extension: floor on the continuity density at this factor of the number-density
    # estimate m_i sum_j W_ij for every material (0: off); left out: 0.5 for the ideal
    # gases, off for the others (engine.DEFAULT_NUMBER_DENSITY_FLOOR)
    number_density_floor: Annotated[float, BeforeValidator(_real), _bound(">=", 0.0), _bound("<", 1.0)] | None = None
    # extension (INTERFACE.md sec. 7): where the step runs; "cuda": one NVIDIA GPU
    # through numba-cuda (impactsph.gpu, docs/gpu.md)
    backend: Annotated[Literal["cpu", "cuda"], _choice("backend", BACKENDS)] = "cpu"
    # extension: the CPU pair loop; "gather" (default) evaluates each pair from both
    # sides (physics/rates.py), "symmetric" each pair once (physics/rates_half.py,
    # measured no faster on 2 threads: docs/performance.md); the same equations,
    # results equal to round-off.  The corrected kernel gradient and r-z always gather.
    pair_loop: Annotated[Literal["gather", "symmetric", "scalar"], _choice("pair loop", PAIR_LOOPS)] = "gather"

    @model_validator(mode="after")
    def _options_that_apply(self) -> "Sph":
        if self.neighbor_skin_max is not None and self.neighbor_skin_max < self.neighbor_skin:
            raise _fail(f"must be >= neighbor_skin ({self.neighbor_skin:g}), got {self.neighbor_skin_max:g}",
                        "neighbor_skin_max")
        if self.density_min_factor is not None and self.density == "summation":
            raise _fail("applies to continuity density only (density = \"summation\" here)",
                        "density_min_factor")
        if self.number_density_floor and self.density == "summation":
            raise _fail("applies to continuity density only (density = \"summation\" here)",
                        "number_density_floor")
        if self.viscosity.switch != "none" and self.backend == "cuda":
            raise _fail("the viscosity switch runs on the CPU backend only (backend = \"cuda\" here)",
                        "viscosity", "switch")
        if not self.variable_h:
            for key in ("h_min_factor", "h_max_factor"):
                if getattr(self, key) is not None:
                    raise _fail("bounds the variable h: needs variable_h = true", key)
        return self


class Output(_Model):
    times: Annotated[list[NonNegative], BeforeValidator(_vector)] = Field(default_factory=list)
    every: Positive | None = None
    checkpoint_every: Positive | None = None
    stats_every: PositiveInt = 1


class Detonation(_Model):
    """Programmed burn lit at ``points`` [m] at ``time`` [s]; front width in h."""

    points: Annotated[list[Vector], BeforeValidator(_vector)]
    time: NonNegative = 0.0
    burn_width: Positive = 3.0

    @model_validator(mode="after")
    def _some_point(self) -> "Detonation":
        if not self.points:
            raise _fail("must list at least one point", "points")
        return self


_STATE_KEYS = ("pressure", "internal_energy", "temperature")


class Body(_Model):
    name: Name | None = None
    material: Name
    shape: Shape
    spacing: Positive
    velocity: Vector | None = None
    density: Positive | None = None
    pressure: Real | None = None
    internal_energy: NonNegative | None = None
    temperature: Positive | None = None
    detonation: Detonation | None = None
    # extension: a body held still (a clamp): its particles keep their initial
    # positions and zero velocity; their density, energy and stress still evolve
    fixed: Bool = False

    @model_validator(mode="after")
    def _one_state(self) -> "Body":
        _at_most_one(self, _STATE_KEYS)
        if self.fixed and self.velocity is not None and any(v != 0.0 for v in self.velocity):
            raise _fail("must be zero (or left out) for a fixed body", "velocity")
        return self


class Boundary(_Model):
    type: Annotated[Literal["symmetry", "wall"], _choice("boundary type", BOUNDARY_TYPES)]
    axis: Annotated[Literal["x", "y", "z"], _choice("axis", AXES)]
    position: Real
    side: Annotated[Literal["positive", "negative"], _choice("side", SIDES)] = "positive"


_REGION_ENERGY_KEYS = ("total_energy", "internal_energy", "pressure", "temperature")
_REGION_VELOCITY_KEYS = ("velocity", "radial_velocity")


class Region(_Model):
    shape: Shape
    total_energy: Positive | None = None
    internal_energy: NonNegative | None = None
    pressure: Real | None = None
    temperature: Positive | None = None
    velocity: Vector | None = None
    radial_velocity: Real | None = None

    @model_validator(mode="after")
    def _sets_something(self) -> "Region":
        keys = _REGION_ENERGY_KEYS + _REGION_VELOCITY_KEYS
        if all(getattr(self, k) is None for k in keys):
            raise _fail(f"sets nothing: give at least one of {', '.join(keys)}")
        _at_most_one(self, _REGION_ENERGY_KEYS)
        _at_most_one(self, _REGION_VELOCITY_KEYS)
        return self


def _at_most_one(model: BaseModel, keys: tuple[str, ...]) -> None:
    given = [k for k in keys if getattr(model, k) is not None]
    if len(given) > 1:
        raise _fail(f"conflicts with {given[0]!r}: set at most one of {', '.join(keys)}", given[1])


def _dimension(v: int) -> int:
    if v not in (1, 2, 3):
        raise _fail(f"must be 1, 2 or 3, got {v}")
    return v


# ------------------------------------------------------------------------------- deck


class Deck(_Model):
    """A validated deck; attribute names are the TOML key names (see module doc)."""

    title: Text = ""
    dimension: Annotated[int, BeforeValidator(_int), AfterValidator(_dimension)]
    geometry: Annotated[Literal["cartesian", "axisymmetric"], _choice("geometry", GEOMETRIES)] = (
        "cartesian"
    )
    time: Time
    sph: Sph = Field(default_factory=Sph)
    output: Output = Field(default_factory=Output)
    materials: dict[str, Material] = Field(default_factory=dict)
    bodies: Annotated[list[Body], _array_of_tables("bodies")]
    boundaries: Annotated[list[Boundary], _array_of_tables("boundaries")] = Field(
        default_factory=list
    )
    regions: Annotated[list[Region], _array_of_tables("regions")] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _bases(cls, data: Any) -> Any:
        """``[materials.NAME] base = "LIBRARY_NAME"`` expanded before validation."""
        if not isinstance(data, Mapping) or not isinstance(data.get("materials"), Mapping):
            return data
        mats = data["materials"]
        if not any(isinstance(m, Mapping) and "base" in m for m in mats.values()):
            return data
        data = dict(data)
        data["materials"] = {n: _apply_base(n, m) if isinstance(m, Mapping) and "base" in m else m
                             for n, m in mats.items()}
        return data

    @model_validator(mode="after")
    def _resolve(self) -> "Deck":
        dim = self.dimension
        if self.geometry == "axisymmetric" and dim != 2:
            raise _fail(
                f"axisymmetric needs dimension 2 (x = r, y = z), deck has dimension {dim}",
                "geometry",
            )
        if self.geometry == "axisymmetric" and self.sph.corrected_kernel_gradient:
            raise _fail("is not available in an axisymmetric (r-z) deck", "sph",
                        "corrected_kernel_gradient")
        if not self.bodies:
            raise _fail("must have at least one body ([[bodies]])", "bodies")

        seen: dict[str, int] = {}
        for i, body in enumerate(self.bodies):
            loc = ("bodies", i)
            if body.name is None:
                body.name = f"body{i}"
            if body.name in seen:
                raise _fail(
                    f"duplicate body name {body.name!r} (also bodies[{seen[body.name]}])",
                    *loc,
                    "name",
                )
            seen[body.name] = i
            _check_shape(body.shape, dim, (*loc, "shape"))
            if body.velocity is None:
                body.velocity = [0.0] * dim
            _check_length(body.velocity, dim, (*loc, "velocity"))
            material = self._material(body.material, (*loc, "material"))
            if body.detonation is not None:
                if material.eos.type != "jwl":
                    raise _fail(
                        f"material {body.material!r} has eos {material.eos.type!r}; "
                        "a detonation needs a jwl eos",
                        *loc,
                        "detonation",
                    )
                for k, point in enumerate(body.detonation.points):
                    _check_length(point, dim, (*loc, "detonation", "points", k))
            if body.temperature is not None and material.specific_heat is None:
                raise _fail(
                    f"material {body.material!r} has no specific_heat to turn a temperature into energy",
                    *loc,
                    "temperature",
                )

        for j, boundary in enumerate(self.boundaries):
            if AXES.index(boundary.axis) >= dim:
                raise _fail(
                    f"axis {boundary.axis!r} needs dimension >= {AXES.index(boundary.axis) + 1}, "
                    f"deck has dimension {dim}",
                    "boundaries",
                    j,
                    "axis",
                )
            if self.geometry == "axisymmetric" and boundary.axis == "x":
                # the axis r = 0 is a boundary by itself; a plane normal to r makes
                # sense only as an outer wall or symmetry at r = R > 0 keeping r < R
                side = getattr(boundary, "side", "positive")
                if boundary.position <= 0.0 or side == "positive":
                    raise _fail(
                        "in an axisymmetric deck x is r >= 0 and the axis r = 0 is a boundary "
                        "by itself; a plane normal to r must lie at r > 0 with side = "
                        f'"negative" (an outer wall), got position {_num(boundary.position)}, '
                        f"side {side!r}",
                        "boundaries",
                        j,
                    )

        for j, region in enumerate(self.regions):
            _check_shape(region.shape, dim, ("regions", j, "shape"))
            if region.velocity is not None:
                _check_length(region.velocity, dim, ("regions", j, "velocity"))

        for k, t in enumerate(self.output.times):  # indices as written, before sorting
            if t > self.time.end:
                raise _fail(
                    f"must be <= time.end ({_num(self.time.end)}), got {_num(t)}",
                    "output",
                    "times",
                    k,
                )
        self.output.times = sorted(set(self.output.times))
        return self

    def _material(self, name: str, loc: tuple) -> Material:
        """The deck's material ``name``; a library one is expanded into ``self.materials``."""
        if name in self.materials:
            return self.materials[name]
        if _library.resolve_name(name) is None:
            deck_names = [n for n in self.materials]
            hint = _did_you_mean(name, deck_names) if deck_names else ""
            if not hint:
                suggestion = _library.suggest(name)
                hint = f" (did you mean {suggestion!r}?)" if suggestion else ""
            known = ", ".join(deck_names + _library.known_names())
            raise _fail(
                f"unknown material {name!r}{hint}; known: {known}; or define [materials.{name}]",
                *loc,
            )
        material = Material.model_validate(_library.get_material(name))
        self.materials[name] = material
        return material

    def resolved_materials(self) -> dict[str, dict]:
        """Every material a body uses, in order of first use (this order gives the
        integer material ids), as plain deck-form dicts with defaults filled in."""
        out: dict[str, dict] = {}
        for body in self.bodies:
            if body.material not in out:
                out[body.material] = self.materials[body.material].model_dump(exclude_none=True)
        return out

    def resolved_dict(self) -> dict:
        """The whole deck with every default filled in and the used library materials
        expanded into ``materials``; no None values (``tomli_w.dumps`` ready).
        ``load_deck(resolved_dict())`` gives an equal Deck."""
        return self.model_dump(exclude_none=True)

    def material_ids(self) -> dict[str, int]:
        """Material name -> integer id (order of first use by the bodies)."""
        return {name: i for i, name in enumerate(self.resolved_materials())}


def _check_length(v: list[float], dim: int, loc: tuple) -> None:
    if len(v) != dim:
        raise _fail(f"must have {dim} components (dimension = {dim}), got {len(v)}", *loc)


def _check_shape(shape: BaseModel, dim: int, loc: tuple) -> None:
    if isinstance(shape, Box):
        _check_length(shape.min, dim, (*loc, "min"))
        _check_length(shape.max, dim, (*loc, "max"))
    elif isinstance(shape, Sphere):
        _check_length(shape.center, dim, (*loc, "center"))
    elif isinstance(shape, Cylinder) and dim != 3:
        raise _fail(
            f"cylinder needs dimension 3, deck has dimension {dim} (use a box)", *loc, "type"
        )


# ------------------------------------------------------------------ error translation


def _unwrap(tp: Any) -> Any:
    while True:
        if get_origin(tp) is Annotated:
            tp = get_args(tp)[0]
            continue
        if get_origin(tp) in (Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
        return tp


def _union_tags(tp: Any) -> dict[str, type] | None:
    """Tag -> model for a discriminated union of models, else None."""
    if get_origin(tp) not in (Union, types.UnionType):
        return None
    tags = {}
    for member in get_args(tp):
        member = _unwrap(member)
        if (
            isinstance(member, type)
            and issubclass(member, BaseModel)
            and "type" in member.model_fields
        ):
            for tag in get_args(member.model_fields["type"].annotation):
                tags[tag] = member
    return tags


def _walk(loc: tuple) -> tuple[list, Any]:
    """Strip union tags from a pydantic loc; also return the type at its end."""
    tp: Any = Deck
    clean: list = []
    for el in loc:
        tp = _unwrap(tp)
        tags = _union_tags(tp) if tp is not None else None
        if tags is not None and isinstance(el, str) and el in tags:
            tp = tags[el]  # the tag of a discriminated union: not part of the key
            continue
        clean.append(el)
        if tp is None:
            continue
        origin = get_origin(tp)
        if origin is list and isinstance(el, int):
            tp = get_args(tp)[0]
        elif origin is dict:
            tp = get_args(tp)[1]
        elif isinstance(tp, type) and issubclass(tp, BaseModel) and el in tp.model_fields:
            tp = tp.model_fields[el].annotation
        else:
            tp = None
    return clean, _unwrap(tp) if tp is not None else None


def _translate(exc: ValidationError, file: str | None) -> DeckError:
    """The first error of a ValidationError as a one-line DeckError."""
    errors = exc.errors()
    first = errors[0]
    if first["type"] == "missing":
        # a misspelt key shows as 'missing' + 'extra' at the same place: report the typo
        for err in errors:
            if err["type"] == "extra_forbidden" and err["loc"][:-1] == first["loc"][:-1]:
                first = err
                break
    kind = first["type"]
    loc, _ = _walk(tuple(first["loc"]))
    value = first.get("input")
    ctx = first.get("ctx") or {}
    if kind == "deck":
        loc += list(ctx.get("subloc", ()))
        message = ctx["message"]
    elif kind == "missing":
        message = "required key is missing"
    elif kind == "extra_forbidden":
        _, parent = _walk(tuple(first["loc"][:-1]))
        allowed = (
            list(parent.model_fields)
            if isinstance(parent, type) and issubclass(parent, BaseModel)
            else []
        )
        word = str(first["loc"][-1])
        message = f"unknown key {word!r}"
        if allowed:
            message += f"{_did_you_mean(word, allowed)}; allowed: {', '.join(allowed)}"
    elif kind in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
        message = f"must be a table, got {_got(value)}"
    elif kind in ("list_type", "tuple_type"):
        message = f"must be an array, got {_got(value)}"
    else:
        message = f"{first['msg']}, got {_got(value)}"
    return DeckError(file, format_key(loc) or "(deck)", message)


# -------------------------------------------------------------------------- load_deck


def load_deck(source: "str | os.PathLike | Mapping | Deck") -> Deck:
    """Read and validate a deck from a TOML file path or an already-parsed dict.

    Raises DeckError (one line, naming file and key) for anything wrong: a missing or
    unreadable file (key ``(file)``), a TOML syntax error (key ``(toml)``), unknown keys,
    wrong types, missing keys, non-physical values, unknown materials, ...
    """
    if isinstance(source, Deck):
        return source
    file: str | None = None
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        file = os.fspath(source)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise DeckError(file, "(file)", "no such file") from None
        except IsADirectoryError:
            raise DeckError(file, "(file)", "is a directory, not a deck file") from None
        except OSError as err:
            raise DeckError(file, "(file)", f"cannot read: {err.strerror or err}") from None
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise DeckError(file, "(toml)", "not UTF-8 text") from None
        except tomllib.TOMLDecodeError as err:
            raise DeckError(file, "(toml)", f"syntax error: {err}") from None
    elif isinstance(source, Mapping):
        data = dict(source)
    else:
        raise DeckError(
            None, "(deck)", f"expected a deck file path or a dict, got {type(source).__name__}"
        )
    try:
        return Deck.model_validate(data)
    except ValidationError as err:
        raise _translate(err, file) from None


# --------------------------------------------------------------------------- describe


def _shape_text(shape: BaseModel) -> str:
    if isinstance(shape, Box):
        return f"box {_vec(shape.min)} .. {_vec(shape.max)}"
    if isinstance(shape, Sphere):
        hollow = f", inner radius {_num(shape.inner_radius)}" if shape.inner_radius > 0 else ""
        return f"sphere at {_vec(shape.center)}, radius {_num(shape.radius)}{hollow}"
    hollow = f", inner radius {_num(shape.inner_radius)}" if shape.inner_radius > 0 else ""
    return (
        f"cylinder from {_vec(shape.base_center)} along {_vec(shape.axis)}, radius "
        f"{_num(shape.radius)}, length {_num(shape.length)}{hollow}"
    )


def describe(deck: Deck, particle_counts: "list[int] | None" = None) -> str:
    """A human summary of a deck for ``impactsph check`` (lengths in m, times in s).

    ``particle_counts`` (optional, one per body) are printed on the body lines.
    """
    lines = [deck.title or "(untitled deck)"]
    lines.append(
        f"  dimension {deck.dimension}, {deck.geometry}; end time {_num(deck.time.end)} s, cfl {_num(deck.time.cfl)}"
    )
    sph = deck.sph
    lines.append(
        f"  sph: {sph.kernel} kernel, h/dx {_num(sph.h_over_dx)}, "
        f"{'variable' if sph.variable_h else 'fixed'} h, {sph.density} density, "
        f"neighbor search {sph.neighbor_search}, viscosity alpha {_num(sph.viscosity.alpha)} "
        f"beta {_num(sph.viscosity.beta)}, artificial stress {_num(sph.artificial_stress.epsilon)}, "
        f"xsph {_num(sph.xsph)}"
    )
    lines.append(f"  bodies ({len(deck.bodies)}):")
    for i, body in enumerate(deck.bodies):
        mat = deck.materials[body.material]
        model = (
            mat.eos.type if mat.strength.type == "none" else f"{mat.eos.type} + {mat.strength.type}"
        )
        if mat.spall_strength is not None:
            model += f", spall at {_num(mat.spall_strength)} Pa"
        elif mat.failure is not None:
            model += (f", spall at {_num(mat.failure.strength)} Pa" if mat.failure.type == "spall"
                      else f", {mat.failure.type} failure")
        count = ""
        if particle_counts is not None and i < len(particle_counts):
            count = f", {particle_counts[i]} particles"
        line = (
            f"    [{i}] {body.name}: {body.material} ({model}), {_shape_text(body.shape)}, "
            f"spacing {_num(body.spacing)}{count}"
        )
        if any(v != 0.0 for v in body.velocity):
            line += f", velocity {_vec(body.velocity)} m/s"
        if body.detonation is not None:
            det = body.detonation
            line += f", detonated at {len(det.points)} point(s), t = {_num(det.time)} s"
        lines.append(line)
    if particle_counts is not None:
        lines.append(f"  particles: {sum(particle_counts)}")
    if deck.boundaries:
        lines.append(f"  boundaries ({len(deck.boundaries)}):")
        for b in deck.boundaries:
            lines.append(f"    {b.type} {b.axis} = {_num(b.position)}, keep {b.side} side")
    else:
        lines.append("  boundaries: none")
    if deck.regions:
        lines.append(f"  regions ({len(deck.regions)}):")
        for r in deck.regions:
            sets = [
                f"{k} {_vec(v) if isinstance(v, list) else _num(v)}"
                for k in _REGION_ENERGY_KEYS + _REGION_VELOCITY_KEYS
                if (v := getattr(r, k)) is not None
            ]
            lines.append(f"    {_shape_text(r.shape)}: {', '.join(sets)}")
    out = deck.output
    parts = []
    if out.times:
        parts.append("times " + _vec(out.times))
    if out.every is not None:
        parts.append(f"every {_num(out.every)} s")
    if out.checkpoint_every is not None:
        parts.append(f"checkpoint every {_num(out.checkpoint_every)} s")
    parts.append(f"stats every {out.stats_every} step(s)")
    lines.append("  output: " + ", ".join(parts))
    return "\n".join(lines)
