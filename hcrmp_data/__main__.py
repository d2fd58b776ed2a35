"""``python -m hcrmp_data`` is the ``hcrmp-data`` command (for a venv without its scripts on PATH)."""

from hcrmp_data.cli import main

main()
