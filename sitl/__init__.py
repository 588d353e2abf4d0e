"""The MAVLink SITL stub: the nonlinear pendulum vehicle as a real MAVLink peer."""
