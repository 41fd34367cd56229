"""Mission files: loading, validation, typed mission objects."""
from .types import Box, Limits, Mission, PlannerOptions, StartState, VerifyOptions, Waypoint

__all__ = ["Box", "Limits", "Mission", "PlannerOptions", "StartState", "VerifyOptions", "Waypoint"]
