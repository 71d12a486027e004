"""Numba kernels: plain ``@njit(cache=True)`` functions on arrays, no other mpfield imports.

Every cell's field lives in a zero-padded buffer ``phi`` of shape ``(n_cells, Mx, My)``; cell i
owns the window ``[0, shape[i, 0]) x [0, shape[i, 1])`` of its slice (its box, MODEL §1) and
every value outside it is 0. Kernels visit only each cell's own window, so the buffer's size
never changes a result. Small structures travel as namedtuples (numba compiles them to plain
structs): :data:`Params` (scalar model parameters, ints typed as ints), :data:`Work` (work arrays)
and :data:`Partners` (the directed adhesion-partner edges with their periodic site maps).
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
])

Partners = namedtuple("Partners", ["start", "nbr", "omega", "xp", "nxp", "yp", "nyp"])

FORM_CODES = {"regularised": 0, "squared": 1, "linear": 2}
VELOCITY_CODES = {"local": 0, "cell": 1, "pressure": 2}

# Maximum number of periodic pieces of one box interval against another (boxes up to 2 L).
MAX_PIECES = 4

# Columns of the per-cell statistics written by boxmoves._box_stats (in boxmoves.recentre_plan,
# boxmoves.adapt_plan and boxmoves.apply_plan)
D_BAD, D_MIN, D_MAX, D_AREA, D_EDGE, D_MASS, D_CX, D_CY, D_EDGE_SIDE = range(9)
N_DIAG = 9
