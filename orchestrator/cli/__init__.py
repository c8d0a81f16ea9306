"""The `eyecosim` command line (`main`): one thin module per subcommand."""

__all__: list[str] = []
