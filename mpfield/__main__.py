"""``python -m mpfield``: the ``mpfield`` command."""

from ._entry import main

main()
