"""``python -m ferl`` is the ``ferl`` command."""

from ferl.cli import main

main()
