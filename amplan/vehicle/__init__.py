"""Vehicle descriptions (YAML / URDF arm) and the Pinocchio model built from them."""
from .description import G, Body, Gripper, Joint, Rotor, Tool, VehicleDescription, load_vehicle
from .model import ArmJets, VehicleModel

__all__ = ["G", "Body", "Gripper", "Joint", "Rotor", "Tool", "VehicleDescription", "load_vehicle",
           "ArmJets", "VehicleModel"]
