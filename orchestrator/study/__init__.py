"""The paper study: robot identification on the plant FMU, reproduce end to end, the report, its figures."""

__all__: list[str] = []
