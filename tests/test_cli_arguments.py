"""Strict command-line arguments, like the strict files: every command refuses a bad option with
one line naming the option and its range, exit status 2, no traceback, and before any work (no
FMU built, no bus opened, no cluster started)."""
import subprocess
import sys

import pytest

from test_harness import cli

# (argv, fragments of the one-line error), at least one per command
CASES = [
    (["build", "--bogus"], ["unrecognized arguments: --bogus"]),
    (["plot"], ["vehicle4wd plot", "required: csv"]),
    (["plot", "no_such.csv"], ["no_such.csv"]),
    (["compare", "a.csv", "b.csv", "--tolerance", "-1"], ["--tolerance", "-1 is not a number >= 0"]),
    (["compare", "a.csv", "b.csv", "--tolerance", "nan"], ["--tolerance", "nan is not a number >= 0"]),
    (["run", "calibration1", "--output-interval", "0"], ["--output-interval", "0 is not a number > 0 s"]),
    (["run", "calibration1", "--output-interval", "-0.01"], ["--output-interval", "> 0 s"]),
    (["run", "calibration1", "--output-interval", "20"], ["--output-interval 20 s is above", "stop time 10 s"]),
    (["run", "calibration1", "--output-interval", "ten"], ["--output-interval", "'ten' is not a number"]),
    (["run", "no_such_scenario"], ["no_such_scenario"]),
    (["bench", "--repeats", "0"], ["--repeats", "0 is not an integer >= 1"]),
    (["bench", "--stop-time", "inf"], ["--stop-time", "inf is not a number > 0 s"]),
    (["bench", "--sweep-points", "-3"], ["--sweep-points", "-3 is not an integer >= 0"]),
    (["sweep", "hill_start", "--workers", "0"], ["--workers", "0 is not an integer >= 1"]),
    (["sweep", "hill_start", "--workers", "1.5"], ["--workers", "'1.5' is not an integer"]),
    (["campaign", "plant_faults", "--workers", "-2"], ["--workers", "-2 is not an integer >= 1"]),
    (["campaign", "plant_faults", "--limit", "0"], ["--limit", "0 is not an integer >= 1"]),
    (["sweep", "hill_start", "--limit", "-1"], ["--limit", "-1 is not an integer >= 1"]),
    (["sil", "parallel_park", "--rt-stop", "0"], ["--rt-stop", "0 is not a number > 0 s"]),
    (["sil", "parallel_park", "--rt-steps", "0.01,-1"], ["--rt-steps", "-1 is not a number > 0 and <= 1 s"]),
    (["sil", "parallel_park", "--rt-steps", ","], ["--rt-steps", "no step given"]),
    (["sil", "parallel_park", "--engine", "cosim"], ["--engine", "invalid choice: 'cosim'"]),
    (["hil", "reverse_uphill", "--duration", "-5"], ["--duration", "-5 is not a number > 0 s"]),
    (["hil", "reverse_uphill", "--ecu-stop-at", "-1"], ["--ecu-stop-at", "-1 is not a number >= 0 s"]),
    (["hil", "reverse_uphill", "--interface", "pcan"], ["--channel is needed with --interface pcan"]),
    (["hil-ecu", "reverse_uphill", "--duration", "0"], ["--duration", "0 is not a number > 0 s"]),
    (["hil-ecu", "reverse_uphill", "--after-done", "nan"], ["--after-done", "nan is not a number"]),
    (["docs", "no_such_part"], ["no generator 'no_such_part'"]),
    (["rt", "--manoeuvre"], ["vehicle4wd-rt: --manoeuvre needs a value"]),
    (["loader", "install"], ["required: fmu"]),
    (["loader", "install", "no_such.fmu"], ["no_such.fmu: no such FMU"]),
]


def run_cli(argv):
    try:
        return cli.main(argv)
    except SystemExit as e:             # argparse's exit (the Parser's one line)
        return e.code


@pytest.mark.parametrize("argv, fragments", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_argument_is_one_line_and_exit_2(argv, fragments, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = run_cli(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured
    assert len(lines) == 1, captured.err
    assert all(f in lines[0] for f in fragments), lines[0]
    assert "built" not in captured.out                 # refused before any work


def test_every_command_has_a_case():
    commands = set(cli.build_parser()._subparsers._group_actions[0].choices)
    assert commands <= {argv[0] for argv, _ in CASES}


def test_socketcan_defaults_to_vcan0_and_virtual_to_its_own_channel():
    parser = cli.build_parser()
    assert cli._channel(parser.parse_args(["hil", "reverse_uphill", "--interface", "socketcan"])) == "vcan0"
    assert cli._channel(parser.parse_args(["hil", "reverse_uphill"])) == "vehicle4wd"
    assert cli._channel(parser.parse_args(["hil-ecu", "reverse_uphill"])) == "vcan0"
    assert cli._channel(parser.parse_args(["hil", "x", "--interface", "pcan", "--channel", "PCAN_USBBUS1"])) \
        == "PCAN_USBBUS1"


def test_no_traceback_from_the_real_command(tmp_path):
    """In its own process (what a user runs): the sweep with 0 workers is refused at once (it
    waited 30 s for Dask and printed its traceback)."""
    proc = subprocess.run([sys.executable, "-m", "test_harness", "sweep", "hill_start", "--workers", "0"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "vehicle4wd sweep: error: argument --workers: 0 is not an integer >= 1"
