"""`python -m companion` runs the onboard companion (`etgoa companion`)."""
import sys

from companion.cli import main

sys.exit(main(["companion", *sys.argv[1:]]))
