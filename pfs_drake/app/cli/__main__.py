"""`python -m pfs_drake.app.cli`: the `pfs-drake` command."""

import sys

from pfs_drake.app.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
