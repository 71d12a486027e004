"""A hand-built sweep directory for the sweep-figure tests (well under a second, no simulation).

``synthetic_sweep(d, taus, sigmas, seeds)`` writes ``d/manifest.csv`` (the layout of
:func:`mpfield.sweep.spec.write_manifest`, read by :mod:`mpfield.io.sweep_layout`), one synthetic trajectory per run under
``d/runs/<id>/out.h5`` (tests/trajhelpers.py; random walks whose step grows with sigma, so every
line differs) and ``d/summary_mean.csv`` with made-up means (D_diff grows with sigma and tau,
dN_final and n_extruded 0 unless given).
"""

from __future__ import annotations

from pathlib import Path

from trajhelpers import write_synthetic

METRICS = ["D_diff", "beta", "dN_final", "psi6_final", "n_extruded"]


def synthetic_sweep(d: Path, taus=(10.0, 1000.0), sigmas=(0.5, 1.5), seeds=(0,), *, runs=True,
                    incomplete=(), dn=None) -> Path:
    """``incomplete``: ids whose trajectory is left ``running`` (read as interrupted); ``dn``: a
    function (tau, sigma) -> final dN mean (default 0 everywhere)."""
    d = Path(d)
    (d / "runs").mkdir(parents=True, exist_ok=True)
    man = ["index,id,adhesion.tau,adhesion.sigma,seed,status"]
    mean = ["adhesion.tau,adhesion.sigma,n_seeds," + ",".join(x for q in METRICS for x in (q, q + "_sem"))]
    i = 0
    for tau in taus:
        for sigma in sigmas:
            for seed in seeds:
                rid = f"sigma{sigma}_tau{tau}_s{seed}"
                status = "interrupted" if rid in incomplete else "complete"
                man.append(f"{i},{rid},{tau!r},{sigma!r},{seed},{status}")
                if runs:
                    (d / "runs" / rid).mkdir(exist_ok=True)
                    write_synthetic(d / "runs" / rid / "out.h5", n_frames=6, with_fields=False,
                                    status="running" if rid in incomplete else "complete",
                                    seed=1 + i, step=0.2 * sigma * (1 + tau / 1000.0))
                i += 1
            vals = [1e-4 * sigma * tau ** 0.5, 0.9, dn(tau, sigma) if dn else 0.0, 0.5, 0.0]
            mean.append(f"{tau!r},{sigma!r},{len(seeds)}," + ",".join(f"{v!r},nan" for v in vals))
    (d / "manifest.csv").write_text("\n".join(man) + "\n")
    (d / "summary_mean.csv").write_text("\n".join(mean) + "\n")
    return d
