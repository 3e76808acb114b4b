"""Documentation that is executed: every shell block of README.md and docs/*.md runs from the
clone as written (with the documented smaller options of its `ci` marker), every synopsis and
inline command names commands and options that exist (tests/doc_commands.py: the rules and the
markers). The blocks are collected from the pages when the tests are collected, so a command is
covered the day it is written; a block that cannot run here must say so in its page."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

import doc_commands
from test_harness import cli

BLOCKS = doc_commands.collect()
RUNNABLE = [b for b in BLOCKS if not b.skip and doc_commands.script(b)]
PARSER = cli.build_parser()
COMMANDS = set(PARSER._subparsers._group_actions[0].choices)


def test_the_pages_have_commands_and_markers_the_collector_understands():
    assert len(RUNNABLE) >= 10 and {b.page for b in RUNNABLE} >= {"README.md", "docs/harness.md", "docs/sil.md"}
    for b in BLOCKS:
        assert not b.marker or b.marker.split()[0] in ("skip", "synopsis", "ci"), f"{b.id}: marker {b.marker!r}"
        if b.marker.startswith("ci"):
            assert b.ci_args(), f"{b.id}: a ci marker names a command and its arguments"
            assert set(b.ci_args()) <= COMMANDS, b.id


def test_a_block_that_cannot_run_here_is_marked():
    for b in BLOCKS:
        text = doc_commands.script(b) or ""
        unmarked = [line for line in text.splitlines() if line.split()[:1] == ["sudo"] or line.rstrip().endswith("&")]
        assert b.skip or not unmarked, f"{b.id}: mark it <!-- doc-test: skip REASON --> ({unmarked[0]})"


def test_synopses_and_inline_commands_name_existing_commands_and_options():
    problems = []
    for b in BLOCKS:
        for line in doc_commands.synopsis_lines(b):
            problems += [f"{b.id}: {p}" for p in doc_commands.synopsis_problems(line, PARSER)]
    for where, command in doc_commands.inline_commands():
        problems += [f"{where}: {p}" for p in doc_commands.synopsis_problems(command, PARSER)]
    assert not problems, problems


def test_the_synopsis_marked_all_shows_every_command():
    marked = [b for b in BLOCKS if b.marker.startswith("synopsis all")]
    assert marked, "a page shows the whole command line (docs/harness.md)"
    for b in marked:
        shown = {(doc_commands.harness_args(line.split()) or [None])[0] for line in b.lines}
        assert COMMANDS <= shown, f"{b.id}: not shown: {sorted(COMMANDS - shown)}"


@pytest.fixture(scope="module")
def built():
    """The artefacts the pages use from dist/ (`python build_fmu.py` writes them all), through the
    build's rebuild checks: built once when missing or stale, shared by every block."""
    from test_harness import hil, sil
    from test_harness.run import simulation
    from vehicle4wd_build import fmus, paths

    simulation.ensure_fmu()
    hil.ensure_native_fmu()
    sil.ensure_ssp(sil.DEFAULT_SSP)
    sil.ensure_ssp(sil.DEFAULT_NATIVE_SSP)
    if not fmus.DBC_DEST.exists() or fmus.DBC_DEST.stat().st_mtime < paths.newest_source_time():
        fmus.build_dbc()


@pytest.mark.parametrize("block", RUNNABLE, ids=[b.id for b in RUNNABLE])
def test_documented_block_runs(block, built):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "MPLBACKEND": "Agg"}
    env.pop("VEHICLE4WD_BUILD_DIR", None)              # the clone's dist/, as the pages say
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", doc_commands.script(block)], cwd=doc_commands.ROOT,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == block.expected_status, (
        f"{block.id} ended with {proc.returncode} (expected {block.expected_status}):\n"
        f"{doc_commands.script(block)}\n--- stderr:\n{proc.stderr[-3000:]}\n--- stdout:\n{proc.stdout[-1500:]}")
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    warnings = [line for line in (proc.stdout + proc.stderr).splitlines() if line.lower().startswith("warning")]
    assert not warnings, f"{block.id}: a documented command warns: {warnings[:4]}"
