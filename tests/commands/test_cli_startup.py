"""A run builds only its own subcommand's parser: the others' modules stay unimported."""
from __future__ import annotations

import subprocess
import sys

from hydrahil.cli import SUBCOMMANDS, build_parser
from hydrahil.commands import SUMMARIES

PROBE = """
import sys
from hydrahil.cli import main
code = main(sys.argv[1:])
print(sorted(m.rsplit(".", 1)[1] for m in sys.modules if m.startswith("hydrahil.commands.")))
sys.exit(code)
"""


def imported_commands(*argv: str) -> tuple[int, str]:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr


def test_busload_run_imports_no_other_subcommand():
    code, modules = imported_commands("busload", "--bitrate", "500000")
    assert code == 0, modules
    others = set(SUBCOMMANDS) - {"busload"}
    assert not others & set(eval(modules)), modules


def test_top_level_help_lists_every_subcommand_with_its_summary_without_building_them():
    parser = build_parser(full=())
    text = parser.format_help()
    for name, summary in SUMMARIES.items():
        assert name in text and summary.split()[0] in text
    full = build_parser()
    # The full parser's own help strings are the same summaries.
    sub = next(a for a in full._actions if a.dest == "command")
    assert {c.dest: c.help for c in sub._choices_actions} == SUMMARIES
