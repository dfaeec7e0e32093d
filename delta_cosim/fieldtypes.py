"""The field types of scenario and sweep files: numbers are numbers, whole numbers are whole, flags are
flags, and a name that becomes a folder stays one folder.

pydantic's lax mode would read ``duration: true`` as 1 s, ``payload: "0.1"`` as 0.1 kg and
``joint: true`` as joint 1. Every numeric field of a file uses these types instead, so a boolean or
text where a number belongs is an error at its line, and a fraction where a whole number belongs
is too (``2.0`` is whole; ``2.5`` is not). The YAML reader already reads ``6.25e3`` as a number.
A scenario's or sweep's ``name`` names its default output folder (``runs/<name>``), so it may not
climb out of it (``../x``) or hold a path separator.
"""
from __future__ import annotations

import math
import numbers
import re
from functools import lru_cache
from typing import Annotated

from pydantic import AfterValidator, BeforeValidator, Field, PlainValidator, Strict, WithJsonSchema


def _number(value):
    """``value`` if it is a number (not a boolean, not text); pydantic then checks its range and kind."""
    if type(value) is float or type(value) is int:  # the common case, without the slower checks below
        return value
    if isinstance(value, bool):
        raise ValueError("a number is needed here, and true/false is not one")
    if not isinstance(value, numbers.Real):
        raise ValueError("a number is needed here")
    return value


Finite = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
NonNegative = Annotated[float, BeforeValidator(_number), Field(ge=0.0, allow_inf_nan=False)]
Positive = Annotated[float, BeforeValidator(_number), Field(gt=0.0, allow_inf_nan=False)]
#: A whole number: ``3`` or ``3.0``, not ``3.5``, ``true`` or ``"3"``.
Whole = Annotated[int, BeforeValidator(_number)]
#: true or false, nothing else (not 0/1, not "yes").
Flag = Annotated[bool, Strict()]


def _parameter_value(value):
    # A plant parameter is a finite number or a boolean; which one the FMU wants is checked against
    # the variable's declared type when the FMU is opened (delta_cosim.cosim.preparation.check_type).
    if type(value) is float and math.isfinite(value):  # the common case, without the slower checks below
        return value
    if isinstance(value, bool):
        return value
    if not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError("a plant parameter is a finite number (or true/false for a Boolean parameter)")
    return float(value)


ParameterValue = Annotated[float | bool, PlainValidator(_parameter_value),
                           WithJsonSchema({"anyOf": [{"type": "number"}, {"type": "boolean"}]})]


def _folder_name(value: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", value):
        raise ValueError("the name becomes a folder (runs/<name>): use letters, digits, _ . - only, not"
                         " starting with a dot (no path separators, no ..)")
    return value


#: A name used as a folder name: letters, digits, ``_ . -``, not starting with a dot (no ``..``, no ``/``).
FolderName = Annotated[str, Field(min_length=1), AfterValidator(_folder_name),
                       WithJsonSchema({"type": "string", "pattern": "^[A-Za-z0-9_-][A-Za-z0-9_.-]*$"})]


@lru_cache(maxsize=None)
def field_names(model: type) -> tuple[str, ...]:
    """A pydantic model class's field names, in order (read once per class: ``model_fields`` is a
    slow property on recent pydantic versions, and the sweeps' hot paths ask for it)."""
    return tuple(model.model_fields)
