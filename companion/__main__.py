"""`python -m companion` is `etgoa companion`."""
import argparse
import sys

from companion import command

parser = argparse.ArgumentParser(prog="python -m companion", description=command.__doc__.splitlines()[0])
command.configure(parser)
try:
    sys.exit(command.main(parser.parse_args()))
except KeyboardInterrupt:
    sys.exit(130)
