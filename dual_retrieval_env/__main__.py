"""``python -m dual_retrieval_env``: the ``dual-retrieval`` command line.

The command line lives in :mod:`baselines.cli`, above the core in the layers
(``docs/design.md``), so the core does not import it: the console script is looked
up among the installed entry points, as ``pip`` installed it.
"""

import sys
from importlib.metadata import entry_points


def main() -> int:
    """Run the ``dual-retrieval`` console script; 2 if it is not installed."""
    scripts = [ep for ep in entry_points(group="console_scripts") if ep.name == "dual-retrieval"]
    if not scripts:
        print("dual-retrieval: the command line is not installed (pip install -e .)", file=sys.stderr)
        return 2
    return scripts[0].load()()


if __name__ == "__main__":
    sys.exit(main())
