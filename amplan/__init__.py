"""amplan — flatness-based kinodynamic planner for aerial manipulators.

Pipeline, one package per stage: mission → vehicle → dynamics → plan → export / plant →
verify → report; `batch` and `cli` on top. Ground floor (used by all): errors, atomic, yamlio,
schema.
"""
import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())
