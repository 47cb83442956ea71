"""The model layer: immutable descriptions of the subject and the bench, the arm's kinematics
(Eq 1-4) and the subject-specific workspace built from them."""

from rehabarm.model.arm import ArmModel, arm_model
from rehabarm.model.bench import BenchLimits, HandleTravel, Setup, Travel
from rehabarm.model.kinematics import DHChain
from rehabarm.model.subject import (
    JOINTS,
    SIDES,
    JointRanges,
    Side,
    SideRanges,
    Subject,
    check_side,
    fm_ue_per_side,
)
from rehabarm.model.workspace import (
    Workspace,
    build_workspace,
    build_workspaces,
    load_workspaces,
    save_workspaces,
)

__all__ = [
    "JOINTS",
    "SIDES",
    "ArmModel",
    "BenchLimits",
    "DHChain",
    "HandleTravel",
    "JointRanges",
    "Setup",
    "Side",
    "SideRanges",
    "Subject",
    "Travel",
    "Workspace",
    "arm_model",
    "build_workspace",
    "build_workspaces",
    "check_side",
    "fm_ue_per_side",
    "load_workspaces",
    "save_workspaces",
]
