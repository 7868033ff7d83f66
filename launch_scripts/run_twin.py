#!/usr/bin/env python3
"""Start the fish_twin node graph (embedded launcher; no ros2 launch needed).

    python launch_scripts/run_twin.py --duration 10 --frequency 6

See ``--help`` and README.md. The logic lives in :mod:`fish_twin.runtime.launcher`.
"""

import sys

from fish_twin.runtime.launcher import main

if __name__ == "__main__":
    sys.exit(main())
