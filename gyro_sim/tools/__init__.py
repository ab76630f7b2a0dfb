"""The command-line tools, one module per executable, and their figures."""
