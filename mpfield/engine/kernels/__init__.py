"""Numba kernels: plain ``@njit(cache=True)`` functions on arrays, no mpfield imports.

Scalar model parameters travel in one float64 array ``params`` indexed by the constants below
(built by :func:`mpfield.engine.energy.kernel_params`).
"""

GAMMA = 0      # gamma
LAM = 1        # lambda
MU = 2         # mu (area-constraint strength)
KAPPA = 3      # kappa
XI = 4         # xi
J0 = 5         # J0
AREA0 = 6      # pi R^2
CAP = 7        # cap width c of b(phi)
FORM = 8       # adhesion form code: 0 regularised, 1 squared, 2 linear
NSMOOTH = 9    # smoothing passes n
VELOCITY = 10  # 0 local, 1 cell
HALO = 11      # 2n + 1
N_PARAMS = 12

FORM_CODES = {"regularised": 0, "squared": 1, "linear": 2}
VELOCITY_CODES = {"local": 0, "cell": 1}

# Maximum number of periodic pieces of one box interval against another (boxes up to 2 L).
MAX_PIECES = 4
