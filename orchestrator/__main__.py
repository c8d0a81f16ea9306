"""``python -m orchestrator`` is the same as the ``eyecosim`` command."""
import sys

from .cli import main

sys.exit(main())
