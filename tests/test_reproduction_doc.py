"""docs/reproduction.md names only configs that exist and validate (issue 6), and its figures exist."""

import re
import shlex
import tomllib
from pathlib import Path

import pytest

from mpfield import Config

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs/reproduction.md").read_text()
SCRIPT = (ROOT / "benchmarks/paper/reproduce.sh").read_text()


def _script_lines():
    """reproduce.sh with ``for k in a b; do ... ${k} ... $k ...`` loops expanded (one line per value)."""
    loops = {}
    for line in SCRIPT.splitlines():
        m = re.match(r"\s*for (\w+) in ([^;]+); do", line)
        if m:
            loops[m.group(1)] = m.group(2).split()
        lines = [line]
        for name, values in loops.items():     # every loop variable of the line (nested loops: all values)
            lines = [re.sub(rf"\$\{{?{name}\b\}}?", v, ln) for ln in lines for v in values]
        yield from dict.fromkeys(lines)


def _named_configs():
    names = set()
    for text in (DOC, "\n".join(_script_lines())):
        for m in re.finditer(r"configs/[\w/{},$.-]+?\.toml", text):
            s = m.group(0)
            brace = re.search(r"\{([^}]*)\}", s)
            if "$" in s:
                raise AssertionError(f"reproduce.sh names {s}: a variable the test cannot expand")
            if brace:   # configs/reproduce/fig2_{solid,fluid}_6x6.toml
                for alt in brace.group(1).split(","):
                    names.add(s[:brace.start()] + alt + s[brace.end():])
            else:
                names.add(s)
    return sorted(names)


NAMED = _named_configs()


def test_report_names_configs():
    assert len(NAMED) >= 6


@pytest.mark.parametrize("name", NAMED)
def test_named_config_exists_and_validates(name):
    path = ROOT / name
    assert path.exists(), f"docs/reproduction.md or reproduce.sh names {name}, which does not exist"
    if "sweep" in tomllib.loads(path.read_text()):
        from mpfield.sweep.spec import expand, parse_spec
        assert expand(parse_spec(path))
    else:
        Config.from_toml(path)


def test_figures_in_the_report_exist():
    for fig in re.findall(r"\(figures/([\w.-]+)\)", DOC):
        assert (ROOT / "docs/figures" / fig).exists(), fig


def test_every_figure_of_the_report_is_written_by_reproduce_sh():
    script = "\n".join(_script_lines())
    figs = set(re.findall(r"figures/([\w.-]+\.(?:png|gif|mp4|json|csv|txt))", DOC))
    assert len(figs) >= 10
    missing = sorted(f for f in figs if f"docs/figures/{f}" not in script)
    assert not missing, f"docs/reproduction.md shows {missing}, which benchmarks/paper/reproduce.sh does not write"


def test_readme_links_the_report_and_shows_the_fig2_pair():
    readme = (ROOT / "README.md").read_text()
    assert "(docs/reproduction.md)" in readme
    m = re.search(r"!\[[^\]]*\]\((docs/figures/fig2_pair\.png)\)", readme)
    assert m and (ROOT / m.group(1)).exists()
    assert "docs/figures/fig2_pair.png" in "\n".join(_script_lines())      # and reproduce.sh redraws it


def test_committed_figures_stay_under_10_MB():
    """Issue 6: the report's figures total under 10 MB (10**7 bytes: the strict reading)."""
    files = [p for p in (ROOT / "docs/figures").rglob("*") if p.is_file()]
    total = sum(p.stat().st_size for p in files)
    biggest = ", ".join(f"{p.name} {p.stat().st_size / 1e6:.2f} MB"
                        for p in sorted(files, key=lambda p: -p.stat().st_size)[:3])
    assert total < 10**7, f"docs/figures holds {total / 1e6:.2f} MB (largest: {biggest}); the limit is 10 MB"


def _cli_lines():
    """(argv, line) of every mpfield command of reproduce.sh (its ``run`` function adds --resume --quiet),
    cut at the shell's ||, |, >, ; and comments; a $variable becomes a placeholder."""
    for line in _script_lines():
        s = line.strip()
        if not re.match(r"(mpfield|run) ", s):
            continue
        s = re.split(r"\s(?:\|\||\||>|;|#)\s", s)[0]
        argv = ["X" if "$" in tok else tok for tok in shlex.split(s)]
        argv = argv[1:] if argv[0] == "mpfield" else ["run", *argv[1:], "--resume", "--quiet"]
        yield argv, line


def test_every_mpfield_command_of_reproduce_sh_parses():
    """Each command's subcommand and options exist (click parses all of them before --help answers)
    and each ``run`` of a shipped config validates with its --set overrides, as the CLI applies them."""
    from click.testing import CliRunner

    from mpfield.cli import cli, load_config

    commands = list(_cli_lines())
    assert len(commands) >= 40
    runner = CliRunner()
    for argv, line in commands:
        r = runner.invoke(cli, [*argv, "--help"])
        assert r.exit_code == 0, f"reproduce.sh: {line.strip()}\n{r.output}"
        if argv[0] == "run" and argv[1].startswith("configs/"):      # not a sweep point (made by the script)
            sets = [argv[k + 1] for k, a in enumerate(argv) if a == "--set"]
            load_config(ROOT / argv[1], sets)            # raises ConfigError naming the bad key or value


# ---- issue 23's audit: its defects must not come back ---------------------------------------------
def _summary_row(item: str) -> str:
    """The summary table's row of item ``item`` ("5." for "| 5. SI, adhesion forms | ...")."""
    rows = [ln for ln in DOC.splitlines() if ln.startswith(f"| {item} ")]
    assert len(rows) == 1, f"the summary table has {len(rows)} rows for item {item}"
    return rows[0]


def test_the_audits_stale_header_and_times_are_gone():
    assert "every run recorded here had fixed square boxes" not in DOC
    assert "≈ 68 min" not in DOC            # the best early rate, not the run's (≈ 74 min on its quiet segment)
    header = "\n".join(ln for ln in (ROOT / "configs/paper_fluid.toml").read_text().splitlines() if ln.startswith("#"))
    assert "76 steps/s" not in header and "3.8 h" not in header


def test_the_extrusion_verdict_says_extrusion_is_not_the_papers():
    row = _summary_row("5.")
    assert "extrusion" in row and "no extrusion" in row


def test_the_two_seed_bootstrap_is_never_quoted_as_evidence_alone():
    for m in re.finditer(r"94 %", DOC):
        around = DOC[max(0, m.start() - 400):m.end() + 400]
        assert "15/16" in around, f"'94 %' without its 15/16 explanation: ...{DOC[m.start() - 80:m.end() + 80]}..."


def test_every_reduced_scan_says_how_far_apart_its_frames_are():
    """⟨ΔN_i⟩ depends on the frame spacing (the paper counts on frames 1000 apart): every smaller-scale
    heading of §2 (Fig. 2) and §3 (the τ–σ scan), the sections that count it, says its spacing."""
    sections = {m.group(1): m.start() for m in re.finditer(r"^## (\d+)\. ", DOC, re.M)}
    text = DOC[sections["2"]:sections["4"]]
    heads = [ln for ln in text.splitlines() if ln.startswith(("### Reduced", "### Long scan"))]
    assert len(heads) >= 3, heads
    for h in heads:
        assert re.search(r"frames \d+ apart", h), h
