"""``python -m dsd_bench.cli``: the same as the ``dsd-bench`` command."""

import sys

from dsd_bench.cli.main import main

sys.exit(main())
