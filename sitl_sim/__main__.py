"""`python -m sitl_sim` runs the SITL rover (`etgoa sitl`)."""
import sys

from companion.cli import main

sys.exit(main(["sitl", *sys.argv[1:]]))
