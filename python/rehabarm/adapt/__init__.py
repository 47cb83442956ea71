"""Adapting the assistance: the RBF networks (Eq 22-25) and TOPSIS (Eq 26) of the difficulty
controller, which chooses each round's admittance k from the errors of Eq 20-21."""

from rehabarm.adapt.difficulty import (
    ControllerSettings,
    Decision,
    DifficultyController,
    DifficultySettings,
)
from rehabarm.adapt.rbf import RBFNetwork
from rehabarm.adapt.topsis import topsis

__all__ = [
    "ControllerSettings",
    "Decision",
    "DifficultyController",
    "DifficultySettings",
    "RBFNetwork",
    "topsis",
]
