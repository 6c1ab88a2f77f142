"""``python -m service`` runs the ``wfw`` command line (the same as the installed ``wfw``)."""

from service.cli import main

main()
