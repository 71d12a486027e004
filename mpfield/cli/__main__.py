"""python -m mpfield.cli"""

from . import main

main()
