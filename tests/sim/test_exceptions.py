"""One exception hierarchy: every error stepbench raises on purpose is a StepbenchError."""

from controllers import exceptions as ce
from sim import exceptions as se


def test_controller_errors_are_stepbench_errors():
    assert issubclass(ce.ControllerError, se.StepbenchError)
    assert issubclass(ce.ShapeError, se.StepbenchError)
    assert issubclass(ce.QPSolveError, se.StepbenchError)
    assert ce.ConfigError is se.ConfigError
    assert issubclass(se.ConfigError, ValueError)


def test_a_cli_catching_stepbench_error_catches_a_controller_config_error():
    from controllers.path import make_path

    try:
        make_path("no-such-path")
    except se.StepbenchError as exc:
        assert "no-such-path" in str(exc)
    else:
        raise AssertionError("make_path accepted an unknown name")
