"""`python -m agents.teleop`: the same as `team teleop`."""

import sys

from agents.teleop.cli import main

sys.exit(main())
