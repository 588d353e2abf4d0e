"""pendulum-companion: a MAVLink companion that damps the pendulum swing of a hovering rotorcraft."""

__version__ = "0.1.0"
