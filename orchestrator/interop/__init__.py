"""Other tools: SSP 1.0 export and import, and third-party engines (libcosim, ecos) running our runs."""

__all__: list[str] = []
