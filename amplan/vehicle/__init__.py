"""The vehicle stage: takes a vehicle YAML file (the arm optionally from a URDF) and gives a frozen
`VehicleDescription` and its `VehicleModel` (Pinocchio free-flyer model, mass properties,
rotor allocation, vectorized chain kinematics and RNEA in `vdyn`)."""
from .types import G, Body, Gripper, Joint, Rotor, Tool, VehicleDescription
from .loader import load_vehicle
from .model import ArmJets, VehicleModel

__all__ = ["G", "Body", "Gripper", "Joint", "Rotor", "Tool", "VehicleDescription", "load_vehicle",
           "ArmJets", "VehicleModel"]
