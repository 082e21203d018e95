"""Robot models, one module each; the imports below are their registration.

A model maps its own input to one body twist (u, s, r); one exact
zero-order-hold step (:func:`mixed_coord.core.geometry.zoh_components`) then
integrates every model, so engines, nodes and metrics treat all models alike
through the contract of :mod:`.base`. To add a model, write one module like
``mecanum.py`` and import it here.
"""

from __future__ import annotations

from .base import MODELS, RobotModel, saturation_scale
from .carlike import CarLike
from .mecanum import Mecanum
from .omni3 import OmniWheel3
from .unicycle import Unicycle

__all__ = [
    "MODELS",
    "RobotModel",
    "saturation_scale",
    "Unicycle",
    "OmniWheel3",
    "Mecanum",
    "CarLike",
    "model_for_letter",
    "type_letters",
]


def type_letters() -> dict:
    """Type-string letter -> registered model name ('u' -> 'unicycle', ...)."""
    return {MODELS.get(n).type_letter: n for n in MODELS}


def model_for_letter(letter: str):
    """The registered model class whose ``type_letter`` is ``letter``."""
    try:
        return MODELS.get(type_letters()[letter])
    except KeyError:
        raise KeyError(letter) from None
