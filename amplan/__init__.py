"""amplan — flatness-based kinodynamic planner for aerial manipulators.

Pipeline: mission → vehicle → ik → spatial → temporal → flatness → export → verify.
"""
import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())
