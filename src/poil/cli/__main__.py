"""``python -m poil.cli``: the ``poil`` command."""

from poil.cli import main

main()
