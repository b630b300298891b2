"""``python -m dual_retrieval_env``: the ``dual-retrieval`` command line."""

import sys

from dual_retrieval_env.cli import main

if __name__ == "__main__":
    sys.exit(main())
