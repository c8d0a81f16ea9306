"""Co-simulation of one run: the run configuration, FMU files, the FMI 2.0 master, blocks, references."""

__all__: list[str] = []
