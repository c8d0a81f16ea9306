"""``python -m orchestrator`` is the same as the ``eyecosim`` command."""
import sys

from orchestrator.cli.main import main

__all__: list[str] = []

if __name__ == "__main__":  # guarded, so that spawn-started worker processes can import it
    sys.exit(main())
