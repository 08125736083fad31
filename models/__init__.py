"""Robot and pedestrian models for the MPC (issue 4): unicycle kinematics, robot profiles,
constant-velocity pedestrian prediction."""

from .pedestrians import METHODS, ZoneForecast, predict_positions, predict_zones
from .profiles import CMD_TYPES, PROFILES, RobotProfile, get_profile, load_profile_yaml
from .unicycle import CONTROL_NAMES, STATE_NAMES, Unicycle

__all__ = [
    "Unicycle", "STATE_NAMES", "CONTROL_NAMES", "RobotProfile", "PROFILES", "get_profile",
    "load_profile_yaml", "CMD_TYPES", "predict_zones", "predict_positions", "ZoneForecast",
    "METHODS",
]
