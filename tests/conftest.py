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


@pytest.fixture(scope="session")
def tracked_run(tmp_path_factory):
    """A small tracked run with its exports: ``handtrack track --export bvh,csv,json``.

    rotate-flex at 160x120, 8 frames from the noisy clicks, the shape refined over the
    first 4 (so that the early frames' joints3d were computed with other bones than the
    final shape's). Returns the run folder (poses.json, overlay.mp4, poses.bvh/csv/json).
    """
    root = tmp_path_factory.mktemp("run")
    seq, out = root / "seq", root / "run"
    assert run_cli(["synth", "rotate-flex", seq, "--frames", "8", "--size", "160x120",
                    "--seed", "3", "--quiet"]) == 0
    assert run_cli(["track", seq / "frames", "--camera", seq / "camera.json", "--init",
                    seq / "init.json", "--strategy", "image", "--refine-frames", "4",
                    "--out", out, "--export", "bvh,csv,json", "--quiet"]) == 0
    return out
