"""Mission files: loading, validation, typed mission objects."""
from .loader import load_missions, parse_missions, quat_from_rpy, safe_name
from .types import Box, Limits, Mission, PlannerOptions, StartState, VerifyOptions, Waypoint

__all__ = ["Box", "Limits", "Mission", "PlannerOptions", "StartState", "VerifyOptions", "Waypoint",
           "load_missions", "parse_missions", "quat_from_rpy", "safe_name"]
