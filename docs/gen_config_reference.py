"""Regenerate the config reference in README.md from mpfield.config.reference_table().

    python docs/gen_config_reference.py     (tests/test_configs.py checks the README against it)
"""

from pathlib import Path

from mpfield.config import reference_table

BEGIN, END = "<!-- config-reference:begin -->", "<!-- config-reference:end -->"


def table() -> str:
    rows = ["| key | default | unit | meaning |", "|---|---|---|---|"]
    for key, default, unit, doc in reference_table():
        d = "—" if default is None else ("`[]`" if default == () else f"`{default!r}`")
        rows.append(f"| `{key}` | {d} | {unit} | {doc} |")
    return "\n".join(rows)


def main():
    p = Path(__file__).resolve().parents[1] / "README.md"
    text = p.read_text()
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    p.write_text(text[:a] + "\n" + table() + "\n" + text[b:])


if __name__ == "__main__":
    main()
