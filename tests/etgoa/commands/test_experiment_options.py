"""`etgoa experiment`'s options: every subcommand keeps its own defaults (argparse shares a parent
parser's actions with its children, so one child's set_defaults once changed the others' --seed)."""
import argparse

from etgoa.commands import experiment
from etgoa.experiments import frontier


def _parse(*argv):
    parser = argparse.ArgumentParser()
    experiment.configure(parser)
    return parser.parse_args(list(argv))


def test_each_experiment_has_its_own_seed_default():
    for name in ("performance", "difficulty", "calibration"):
        assert _parse(name).seed == 0, name
    assert _parse("frontier").seed is None  # its command picks the population's test seed
    assert _parse("frontier", "--seed", "5").seed == 5 and _parse("performance", "--seed", "5").seed == 5
    assert frontier.DEFAULT_SEED not in (0, 42)
