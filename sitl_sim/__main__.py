"""`python -m sitl_sim` is `etgoa sitl`."""
import argparse
import sys

from sitl_sim import cli

parser = argparse.ArgumentParser(prog="python -m sitl_sim", description=cli.__doc__.splitlines()[0])
cli.configure(parser)
try:
    sys.exit(cli.main(parser.parse_args()))
except KeyboardInterrupt:
    sys.exit(130)
