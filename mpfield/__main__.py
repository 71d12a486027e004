"""``python -m mpfield``: the ``mpfield`` command (as ``python -m mpfield.cli``)."""

from .cli import main

main()
