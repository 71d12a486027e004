"""The paper-scale campaign of issue 23: the tau-sigma points of Fig. 3 / S1 / S2 on the paper's own
10 x 10 tissue and T = 1.8e5, three seeds per point (one at sigma = 0.9, 1.3, tau = 1e4), run through ``mpfield sweep``, each finished run
leaving a small committed record, and every table, figure and verdict rebuilt from those records.

    python -m benchmarks.paper.campaign status              # what is missing / running / done
    python -m benchmarks.paper.campaign run [--tier core] [--jobs 2 --threads 1]
    python -m benchmarks.paper.campaign record              # records of the complete runs
    python -m benchmarks.paper.campaign report [--check]    # tables, figures, verdicts from the records

Layout (docs/campaign/README.md):

- ``configs/campaign/*.toml``: the base config (configs/paper_fluid.toml with extrusion and rare field
  frames) and one sweep spec per part of a tier (:data:`PAPER`);
- ``runs/campaign/<spec>/``: the sweep directories (trajectories, never committed), and
  ``runs/campaign/log.jsonl``: one line per ``run`` invocation and one per sweep it starts (UTC time, git
  commit), from which a record names the commit each segment of a run was started from;
- ``docs/campaign/records/<run id>.json``: one record per finished run (:mod:`.records`);
- ``docs/campaign/report.md``, ``report.json`` and the PNGs beside them, and the marked blocks of
  docs/reproduction.md: written by ``report`` (:mod:`.report`) from the records alone.

Modules: :mod:`.stats` (seed means, the verdict rules: pure functions of numbers), :mod:`.records`
(one run -> one record), :mod:`.report` (records -> outputs), :mod:`.__main__` (the command).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class Part:
    """One sweep spec of the campaign: ``name`` (its sweep directory under the campaign's runs), the
    ``tier`` it belongs to ("core" / "second") and the spec file."""
    name: str
    tier: str
    spec: Path
    what: str


@dataclass(frozen=True)
class Campaign:
    """Where a campaign's specs, sweep directories, records and outputs live. :data:`PAPER` is the
    paper-scale campaign; tests build small ones in a temporary directory."""
    parts: tuple[Part, ...]
    runs: Path                      # sweep directories: runs/<part.name>/, and log.jsonl
    records: Path                   # <run id>.json
    out: Path                       # report.md, report.json, *.png
    doc: Path | None = None         # docs/reproduction.md (its marked blocks), None: not updated
    tiers: tuple[str, ...] = ("core", "second")

    def part(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    def sweep_dir(self, part: Part) -> Path:
        return self.runs / part.name

    @property
    def log(self) -> Path:
        return self.runs / "log.jsonl"


CONFIGS = ROOT / "configs/campaign"
PAPER = Campaign(
    parts=(Part("core_tau", "core", CONFIGS / "core_tau.toml", "σ = 1.1 × τ ∈ {1e2, 3.16e2, 1e3, 3.16e3, 1e4} × 3 seeds"),
           Part("core_sigma", "core", CONFIGS / "core_sigma.toml", "σ ∈ {0.5, 0.7, 0.9} × τ = 1e3 × 3 seeds"),
           Part("second_s15", "second", CONFIGS / "second_s15.toml", "σ = 1.5 × τ ∈ {1e3, 1e4} × 3 seeds"),
           Part("second_tau1e4", "second", CONFIGS / "second_tau1e4.toml", "σ ∈ {0.9, 1.3} × τ = 1e4, seed 0")),
    runs=ROOT / "runs/campaign",
    records=ROOT / "docs/campaign/records",
    out=ROOT / "docs/campaign",
    doc=ROOT / "docs/reproduction.md",
)

__all__ = ["Campaign", "Part", "PAPER", "ROOT"]
