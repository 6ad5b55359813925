"""``python -m chatter_monitor.cli``: the ``chatter-monitor`` command."""

import sys

from chatter_monitor.cli.main import main

sys.exit(main())
