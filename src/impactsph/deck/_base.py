"""Deck vocabulary: the choice lists, DeckError and its key paths, the scalar value
types and validators every deck model is built from (impactsph.deck)."""

import difflib
import math
import numbers
import os
import re
from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
)
from pydantic_core import PydanticCustomError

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


