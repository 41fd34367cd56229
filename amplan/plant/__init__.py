"""The plant: an FMI 2.0 Co-Simulation FMU of the vehicle, its cache and co-simulation.

The forward dynamics are derived with CasADi independently of the planner's Pinocchio model
(`dynamics`), generated as plain C and wrapped in hand-written fmi2 functions (`fmu`), cached by
vehicle hash (`cache`) and driven through FMPy (`cosim`). Heavy imports (CasADi, FMPy) happen
inside the functions that need them.
"""
from .cache import cached_fmu_path, default_cache_dir, ensure_fmu
from .cosim import InitialState, PlantSim, PlantState
from .fmu import GENERATOR_VERSION, BuildResult, build_fmu, build_key, model_identifier

__all__ = ["BuildResult", "GENERATOR_VERSION", "InitialState", "PlantSim", "PlantState",
           "build_fmu", "build_key", "cached_fmu_path", "default_cache_dir", "ensure_fmu",
           "model_identifier"]
