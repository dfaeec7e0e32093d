"""The field types of scenario and sweep files; they live in :mod:`delta_cosim.fieldtypes`, which the
trajectory types use too without importing the scenario package."""
from ..fieldtypes import Finite, Flag, FolderName, NonNegative, ParameterValue, Positive, Whole  # noqa: F401
