"""The plant stage: takes a VehicleDescription and gives an FMI 2.0 Co-Simulation FMU of the
vehicle (forward dynamics derived with CasADi independently of the planner, generated as C).

`dynamics` (the Lagrangian), `variables` (the FMU's variables), `fmu` (C sources, gcc, the zip),
`cache` (built FMUs keyed by the vehicle). Co-simulation is in `amplan.verify.cosim`.
Heavy imports (CasADi, FMPy) happen inside the functions that need them.
"""
from .cache import cached_fmu_path, default_cache_dir, ensure_fmu
from .fmu import GENERATOR_VERSION, BuildResult, build_fmu, build_key, model_identifier

__all__ = ["BuildResult", "GENERATOR_VERSION", "build_fmu", "build_key", "cached_fmu_path",
           "default_cache_dir", "ensure_fmu", "model_identifier"]
