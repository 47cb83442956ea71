"""The robot's loop under Python's control: the core's loop thread (:class:`ControlLoop`), the
devices it runs on, the tasks it gives the simulated subject, and the settings of the loop a
protocol gives (field, limits, coupling)."""

from rehabarm.control.devices import parse_device
from rehabarm.control.loop import ControlLoop, LoopReport
from rehabarm.control.settings import CouplingSettings, FieldSettings, LimitSettings

__all__ = [
    "ControlLoop",
    "CouplingSettings",
    "FieldSettings",
    "LimitSettings",
    "LoopReport",
    "parse_device",
]
