"""Shared test helpers."""

import pytest

from handtrack.cli import main


def run_cli(argv):
    """``main(argv)``'s exit status, argparse's SystemExit included."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


class CLI:
    """Run the command line in-process and check its bad-input contract."""

    def __init__(self, capsys):
        self.capsys = capsys

    def __call__(self, argv):
        return run_cli(argv)

    def one_line_error(self, argv, *fragments):
        """Exit status 2, one line on stderr holding every fragment, no traceback."""
        self.capsys.readouterr()
        assert run_cli(argv) == 2
        err = self.capsys.readouterr().err
        assert err.count("\n") == 1 and err.endswith("\n"), err
        assert "Traceback" not in err
        for fragment in fragments:
            assert str(fragment) in err, err
        return err


@pytest.fixture
def cli(capsys):
    """The command line, with ``cli.one_line_error(argv, *fragments)``."""
    return CLI(capsys)
