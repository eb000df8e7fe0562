"""calib: rig files, calibration tables and the calibration wizard's logic: Track → servo
targets. Knows nothing of how bytes reach a servo."""

from .planner import slowed, source_values, targets
from .rig import BusConfig, Channel, Idle, Rig, RigError, Safety
from .rigfile import load_rig, loads_rig, shipped_rigs
from .safety import clamp_step
from .servo_track import ChannelReport, ServoTrack, TargetReport
from .sources import Source, parse_source
from .table import Table

__all__ = [
    "BusConfig",
    "Channel",
    "ChannelReport",
    "Idle",
    "Rig",
    "RigError",
    "Safety",
    "ServoTrack",
    "Source",
    "Table",
    "TargetReport",
    "clamp_step",
    "load_rig",
    "loads_rig",
    "parse_source",
    "shipped_rigs",
    "slowed",
    "source_values",
    "targets",
]
