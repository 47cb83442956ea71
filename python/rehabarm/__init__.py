"""rehabarm: robot-assisted bilateral upper-limb rehabilitation on end-effector robots.

Implements Miao et al. 2024 (Front. Neurosci. 18:1473755): a subject-specific workspace from a
7-DOF arm model (Eq 1-4), the compliant repulsive field at its boundary with the learning of
its eta (Eq 5-11), the performance indicators and their desired values (Eq 12-19), and the
RBF network with TOPSIS that chooses the difficulty level (Eq 20-26).

The compiled real-time core is :mod:`rehabarm._core`; importing rehabarm checks that it was
built from the same version as this Python code.
"""

from rehabarm import _core
from rehabarm.adapt.difficulty import ControllerSettings, Decision, DifficultyController
from rehabarm.adapt.rbf import RBFNetwork
from rehabarm.adapt.topsis import topsis
from rehabarm.assess.desired import DesiredIndicators, desired_indicators
from rehabarm.assess.indicators import Indicators, IndicatorSettings, measure
from rehabarm.errors import BoundaryError, ConfigError, InputError, RehabarmError, WorkspaceError
from rehabarm.field.learning import EtaDecision, EtaLearner
from rehabarm.field.repulsive import RepulsiveField
from rehabarm.model.arm import ArmModel, arm_model
from rehabarm.model.bench import Setup
from rehabarm.model.kinematics import DHChain
from rehabarm.model.subject import JOINTS, SIDES, JointRanges, Subject
from rehabarm.model.workspace import (
    Workspace,
    build_workspace,
    build_workspaces,
    load_workspaces,
    save_workspaces,
)

__version__ = "0.1.0"

if _core.core_version() != __version__:  # a stale extension next to newer Python code
    raise ImportError(
        f"rehabarm {__version__} found the compiled core rehabarm._core {_core.core_version()}: "
        "rebuild it (make install, or maturin develop)"
    )

__all__ = [
    "JOINTS",
    "SIDES",
    "ArmModel",
    "BoundaryError",
    "ConfigError",
    "ControllerSettings",
    "DHChain",
    "Decision",
    "DesiredIndicators",
    "DifficultyController",
    "EtaDecision",
    "EtaLearner",
    "IndicatorSettings",
    "Indicators",
    "InputError",
    "JointRanges",
    "RBFNetwork",
    "RehabarmError",
    "RepulsiveField",
    "Setup",
    "Subject",
    "Workspace",
    "WorkspaceError",
    "__version__",
    "arm_model",
    "build_workspace",
    "build_workspaces",
    "desired_indicators",
    "load_workspaces",
    "measure",
    "save_workspaces",
    "topsis",
]
