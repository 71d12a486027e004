"""The engine: the model's physics and its kernels, everything :class:`Simulation` needs and nothing
that reads files or parses arguments (MODEL §1–§5).

    kernels/      numba stencils on plain arrays (no mpfield imports)
    boxes.py      cell boxes on the periodic lattice: origins, centres, lattice <-> box maps
    state.py      TissueState: the arrays that continue a run bitwise
    neighbours.py interacting box pairs and the geometric neighbour graph (MODEL §4)
    energy.py     free energy F and its exact derivative mu (MODEL §2–3)
    adhesion.py   the OU process on omega_ij and the protocol pins (MODEL §4)
    initial.py    initial tissues (MODEL §6)
    integrator.py one time step: neighbours, OU, pins, Heun, re-centring, health checks (MODEL §5)
    simulation.py Simulation(Config): the engine's Python API
"""
