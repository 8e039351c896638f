"""`python -m companion` is `etgoa companion`."""
import argparse
import sys

from companion import cli

parser = argparse.ArgumentParser(prog="python -m companion", description=cli.__doc__.splitlines()[0])
cli.configure(parser)
try:
    sys.exit(cli.main(cli.parse(parser, sys.argv[1:])))
except KeyboardInterrupt:
    sys.exit(130)
