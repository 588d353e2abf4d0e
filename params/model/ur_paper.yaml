# The unmanned rotorcraft (UR) pendulum of Sun & Duan, Table I, plus the
# aerodynamic terms that turn the ideal linear model (eq. 8) into eq. 9.
# This file is the one source of truth for the physical model: the companion,
# the SITL stub, the tuner and the tests all load it through companion.model.
# Units: SI, radians.  See docs/model.md for the derivation.
name: ur_paper
source: "Sun & Duan, Table I and eq. 9"

mass_suspension: 10.0   # m   [kg]  mass of the suspension centre (no effect with an acceleration input)
mass_pendulum: 20.0     # m_t [kg]  pendulum mass
length: 0.86            # l   [m]   suspension point to pendulum mass
gravity: 9.8            # g   [m/s^2]

# Rotational inertia of the pendulum about its own centroid, as a fraction of
# m_t l^2.  Eq. 4's 1/6 m_t l^2 terms imply J = m_t l^2 / 3, which is what
# gives eq. 8 its 3/(4 l) and 3 g/(4 l).
inertia_ratio: 0.3333333333333333

# Velocity columns of eq. 9 (eq. 8 has zeros there), identified by the
# paper at the length above.  Rows are x_ddot and phi_ddot; columns are
# x_dot [m/s] and phi_dot [rad/s].  companion.model turns them into a drag on
# the suspension point plus the pendulum's own aerodynamic terms, so the
# nonlinear model's Jacobian at hover equals eq. 9 exactly.
eq9_velocity_terms:
  xdd_xd: -0.65      # [1/s]
  xdd_phid: 0.65     # [m/(s rad)]
  phidd_xd: 0.5669   # [rad/(m s)]
  phidd_phid: -0.3924  # [1/s]
