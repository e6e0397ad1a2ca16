"""``python -m auvplan`` runs the command line."""
from .cli import main

main()
