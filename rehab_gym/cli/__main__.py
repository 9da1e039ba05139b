"""Run the CLI as ``python -m rehab_gym.cli``."""

import sys

from rehab_gym.cli import main

sys.exit(main())
