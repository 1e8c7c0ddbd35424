"""Env steps/s, physics only and with rendering, side by side (same as ``cathlog bench sim``)."""

import sys

from cathlog.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "sim", *sys.argv[1:]]))
