"""`python -m companion` is `etgoa companion`."""
import argparse
import sys

from companion import cli

parser = argparse.ArgumentParser(prog="python -m companion", description=cli.__doc__.splitlines()[0])
cli.configure(parser)
try:
    sys.exit(cli.main(parser.parse_args()))
except KeyboardInterrupt:
    sys.exit(130)
