"""Assertions shared by the command-line tests (imported by the test modules; holds no tests)."""

from vbitools.cli import main


def user_error(capsys, argv, *fragments):
    """Run ``main(argv)``; assert exit 2 and one error line on stderr, no traceback, holding every fragment."""
    try:
        status = main([str(arg) for arg in argv])
    except SystemExit as exit:          # argparse's own mistakes (unknown option, invalid choice)
        status = exit.code
    err = capsys.readouterr().err
    assert status == 2, err
    # warnings (``vbitools: warning: ...``) may precede it; the error itself is one line
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("vbitools: warning: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"vbitools {argv[0]}: error: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]
