# A slung payload: a 1 kg point mass on a 3 m line under a small multirotor.
# Loaded through companion.model like every model (the SITL's --vehicle slung
# default).  A point mass has no inertia of its own (inertia_ratio 0, so
# k = 1/l and the small-swing period is 2 pi sqrt(l/g) = 3.47 s), and no
# aerodynamic terms are modelled: the open-loop swing does not decay.
# Units: SI, radians.
name: slung_1kg_3m
source: "point-mass slung payload (pendulum-companion SITL)"

mass_suspension: 2.0    # [kg] the carrying vehicle (no effect with an acceleration input)
mass_pendulum: 1.0      # [kg] the payload
length: 3.0             # [m]  line length, attachment point to payload
gravity: 9.8            # [m/s^2]
inertia_ratio: 0.0      # point mass
