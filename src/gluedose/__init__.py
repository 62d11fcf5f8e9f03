"""gluedose: glue dosing control for particleboard lines.

Layers (each imports only those below it): errors/validation → plants · controllers · signals →
simulation · metrics → experiments · line → report · cli.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
