"""``python -m orchestrator`` is the same as the ``eyecosim`` command."""
import sys

__all__: list[str] = []

from .cli import main

sys.exit(main())
