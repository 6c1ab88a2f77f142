"""``python -m service.cli`` runs the ``wfw`` command line, as ``python -m service`` does."""

from service.cli import main

main()
