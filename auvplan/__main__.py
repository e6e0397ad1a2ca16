"""``python -m auvplan`` runs the command line."""
from auvplan.cli import main

main()
