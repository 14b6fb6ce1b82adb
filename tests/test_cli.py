"""The multipoint-ctrl command: argument errors are one-line messages, not tracebacks."""

import pytest

from multipoint_ctrl import cli


@pytest.mark.parametrize("command", [["reproduce"], ["demo", "panda"]])
def test_unwritable_out_is_a_clear_error(command, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exc:
        cli.main([*command, "--out", str(blocker / "sub")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--out" in err and "a_file" in err and "Traceback" not in err


def test_unknown_subcommand_and_demo(capsys):
    with pytest.raises(SystemExit):
        cli.main(["nonsense"])
    with pytest.raises(SystemExit):
        cli.main(["demo", "ur5"])
    assert "invalid choice" in capsys.readouterr().err
