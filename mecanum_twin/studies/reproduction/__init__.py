"""The reproduction study: the paper's Section 5 cases, its claims and their verdicts, the report and figures,
and the ``reproduce`` command."""
