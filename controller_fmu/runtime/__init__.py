"""Standard-library-only code that runs inside the controller FMUs (relative imports only)."""

__all__: list[str] = []
