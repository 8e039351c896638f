"""`etgoa companion --config FILE`: the long flag names as TOML keys, flags over the file, one line per bad key."""
import argparse

import pytest

from companion import cli


def _parse(tmp_path, text, *argv):
    cfg = tmp_path / "companion.toml"
    cfg.write_text(text)
    p = argparse.ArgumentParser(prog="etgoa companion")
    cli.configure(p)
    return cli.parse(p, ["demo.toml", "--config", str(cfg), *argv]), cfg


def test_the_file_sets_flags_and_the_command_line_overrides_it(tmp_path):
    args, _ = _parse(tmp_path, 'connect = "udpin:0.0.0.0:14541"\nlink-timeout = 3\nseed = "auto"\n'
                               'service = true\nmax_restarts = 4\narm = false\nauthority = "advise"\n',
                     "--authority", "propose")
    assert args.connect == "udpin:0.0.0.0:14541" and args.link_timeout == 3.0 and args.seed is None
    assert args.service and args.max_restarts == 4 and args.arm is False
    assert args.authority == "propose"  # the flag wins
    assert args.on_stop == "auto" and args.wait == 30.0  # untouched defaults


@pytest.mark.parametrize("text, says", [
    ('conect = "x"\n', "key 'conect' is not a flag"),
    ('authority = "boss"\n', "key 'authority': must be one of advise"),
    ('wait = "soon"\n', "key 'wait': could not convert"),
    ('service = "yes"\n', "key 'service': must be true or false"),
    ('spec = "demo.toml"\n', "key 'spec' is set on the command line"),
    ('connect = \n', "not TOML"),
])
def test_a_bad_file_is_one_line_naming_file_and_key_and_exit_2(tmp_path, capsys, text, says):
    with pytest.raises(SystemExit) as e:
        _parse(tmp_path, text)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path / "companion.toml") in err and says in err, err


def test_without_config_parsing_is_argparse_as_before(tmp_path):
    p = argparse.ArgumentParser(prog="etgoa companion")
    cli.configure(p)
    args = cli.parse(p, ["demo.toml", "--seed", "3"])
    assert args.seed == 3 and args.config is None and not args.service
