"""``python -m handprior``: the same command as ``handprior``."""

from handprior.cli import main

main()
