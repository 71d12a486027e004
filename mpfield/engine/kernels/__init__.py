"""Numba kernels: plain ``@njit(cache=True)`` functions on arrays, no other mpfield imports.

Every cell's field lives in a zero-padded buffer ``phi`` of shape ``(n_cells, Mx, My)``; cell i
owns the window ``[0, shape[i, 0]) x [0, shape[i, 1])`` of its slice (its box, MODEL §1) and
every value outside it is 0. Kernels visit only each cell's own window, so the buffer's size
never changes a result. Small structures travel as namedtuples (numba compiles them to plain
structs): :data:`Params` (scalar model parameters, ints typed as ints), :data:`Work` (work arrays),
:data:`Partners` (the directed adhesion-partner edges with their periodic site maps), and
:data:`BoxLimits` and :data:`BoxThresholds` (the adaptive-box rule). Codes are module-level ints
(compile-time constants in the kernels): FORM_*, VELOCITY_*, SIDE_* and the D_* statistics columns.
"""

from collections import namedtuple

Params = namedtuple("Params", [
    "gamma",     # gamma (float)
    "lam",       # lambda (float)
    "mu",        # area-constraint strength mu (float)
    "kappa",     # repulsion kappa (float)
    "xi",        # friction xi (float)
    "J0",        # relaxation rate J0 (float)
    "area0",     # pi R^2 (float)
    "cap",       # cap width c of b(phi) (float)
    "form",      # adhesion form: FORM_CODES (int)
    "n_smooth",  # smoothing passes n (int)
    "velocity",  # velocity reading: VELOCITY_CODES (int)
    "halo",      # 2n + 1 (int)
])

Work = namedtuple("Work", [
    "u",      # (n, Mx, My) b(phi)
    "area",   # (n,) A_i
    "P2",     # (n, Mx, My) sum_{j != i} phi_j^2 on i's box
    "Y",      # (n, Mx + 2h, My + 2h) Y_i, then scratch of S^n L S^n
    "T",      # (n, Mx + 2h, My + 2h) S^n L S^n Y_i
    "pad",    # (n, Mx + 2, My + 2) phi_i with a zero ring round its window
    "sum2",   # (Lx, Ly) sum_j phi_j^2 on the lattice
    "mu",     # (n, Mx, My) chemical potential
    "pm",     # (n, Mx, My) phi_i mu_i^int ("pressure" reading)
    "press",  # (Lx, Ly) interaction pressure P = sum_m phi_m mu_m^int on the lattice ("pressure")
    "vel",    # (n, 2) rigid cell velocities of the last RHS ("cell" and "pressure")
    # one thread's scratch of the RHS kernels (fields.rhs_local, rhs_cell; leading axis: the most
    # threads numba may run)
    "tpad",   # (threads, Mx + 2, My + 2) as pad
    "tP2",    # (threads, Mx, My) as P2
    "tY",     # (threads, Mx + 2h, My + 2h) as Y
    "tT",     # (threads, Mx + 2h, My + 2h) as T
    "tmu",    # (threads, Mx, My) as mu (the "cell" reading; the "local" one does not store mu)
])

Partners = namedtuple("Partners", ["start", "nbr", "omega", "xp", "nxp", "yp", "nyp"])

BoxLimits = namedtuple("BoxLimits", [
    "min_side",  # box.min, the smallest side [sites] (int)
    "max_x",     # the largest side along x [sites] (int; box.max and the domain)
    "max_y",     # the largest side along y [sites] (int)
    "step",      # box.step: a side grows or shrinks by this many sites (int)
])

BoxThresholds = namedtuple("BoxThresholds", [
    "grow",    # box.grow: a border row above it moves its side out (float)
    "shrink",  # box.shrink: step + 1 outer rows at or below it move their side in (float)
])

# adhesion forms b(phi) (MODEL §2) and velocity readings (MODEL §3), as Params.form / Params.velocity
FORM_REGULARISED, FORM_SQUARED, FORM_LINEAR = 0, 1, 2
FORM_CODES = {"regularised": FORM_REGULARISED, "squared": FORM_SQUARED, "linear": FORM_LINEAR}
VELOCITY_LOCAL, VELOCITY_CELL, VELOCITY_PRESSURE = 0, 1, 2
VELOCITY_CODES = {"local": VELOCITY_LOCAL, "cell": VELOCITY_CELL, "pressure": VELOCITY_PRESSURE}

# Sides of a box: the columns of a move plan and the values of D_EDGE_SIDE; axis ax has its low side
# at 2 ax and its high side at 2 ax + 1.
SIDE_MINUS_X, SIDE_PLUS_X, SIDE_MINUS_Y, SIDE_PLUS_Y = range(4)

# Maximum number of periodic pieces of one box interval against another (boxes up to 2 L).
MAX_PIECES = 4

# Columns of the per-cell statistics written by boxmoves._box_stats (in boxmoves.recentre_plan,
# boxmoves.adapt_plan and boxmoves.apply_plan)
D_BAD, D_MIN, D_MAX, D_AREA, D_EDGE, D_MASS, D_CX, D_CY, D_EDGE_SIDE = range(9)
N_DIAG = 9
