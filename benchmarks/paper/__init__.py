"""The reproduction of the paper (docs/reproduction.md): driver script, verdict rules and studies; see README.md."""
