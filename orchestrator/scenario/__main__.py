"""``python -m orchestrator.scenario`` prints the reference part of docs/scenarios.md."""
from .schema import schema_markdown

if __name__ == "__main__":
    print(schema_markdown(), end="")
