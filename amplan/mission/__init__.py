"""The mission stage: takes a mission YAML file (or a folder, or a `missions:` list) and gives
validated, frozen `Mission` objects (waypoints, limits, planner, verify and export options, vehicle).

Every problem of a file is reported at once as file:line: field: expected …, found ….
"""
from ..rotations import quat_from_rpy
from .loader import load_missions, parse_missions, safe_name
from .types import (Box, ExportOptions, Limits, Mission, PlannerOptions, StartState, VerifyOptions,
                    Waypoint)

__all__ = ["Box", "ExportOptions", "Limits", "Mission", "PlannerOptions", "StartState", "VerifyOptions", "Waypoint",
           "load_missions", "parse_missions", "quat_from_rpy", "safe_name"]
