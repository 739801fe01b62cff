"""Hostile CAN matrices through the command line: one ``error:`` line, no traceback, never a run."""
import subprocess
import sys

import pytest
from test_cli_errors import assert_one_line_error

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.codec import DBC_SIZE_LIMIT

BASE = VALVE_CYLINDER.dbc.read_text()


def _edited(old, new):
    assert old in BASE, old
    return BASE.replace(old, new)


def _many_messages(count):
    head, sep, tail = BASE.partition('\n\nCM_ "CAN matrix')
    extra = "".join(f'BO_ {0x80000000 | (4096 + i)} Extra{i}: 8 Plant\n SG_ Value{i} : 0|8@1+ (1,0) [0|1] "" Controller\n\n'
                    for i in range(count))
    return head + "\n\n" + extra + sep.lstrip("\n") + tail


HOSTILE = {
    "overlapping.dbc": (_edited(" SG_ PistonVelocity : 44|18@1-", " SG_ PistonVelocity : 38|18@1-"), "overlapping"),
    "duplicate_id.dbc": (_edited("BO_ 257 PlantPressure", "BO_ 256 PlantPressure"), "identical masked frame ids"),
    "multiplexed.dbc": (_edited(" SG_ PressureA : 24|16@1+", " SG_ PressureA M : 24|16@1+")
                        .replace(" SG_ PressureB : 40|16@1+", " SG_ PressureB m1 : 40|16@1+"), "is multiplexed"),
    "no_data_id.dbc": (_edited('BA_ "E2E_DataID" BO_ 256 32;\n', "").replace('BA_DEF_DEF_ "E2E_DataID" 0;\n', ""),
                       "no E2E_DataID"),
    "no_cycle_time.dbc": (_edited('BA_ "GenMsgCycleTime" BO_ 256 1;', 'BA_ "GenMsgCycleTime" BO_ 256 0;'),
                          "no GenMsgCycleTime"),
    "data_id_not_a_byte.dbc": (_edited('BA_ "E2E_DataID" BO_ 384 48;', 'BA_ "E2E_DataID" BO_ 384 300;')  # profile 2
                               .replace('BA_DEF_ BO_ "E2E_DataID" INT 0 65535;', 'BA_DEF_ BO_ "E2E_DataID" INT 0 999;'),
                               "is not a byte"),
    "too_long.dbc": (_edited("BO_ 128 ValveCommandFrame: 5", "BO_ 128 ValveCommandFrame: 64"), "more than its frame"),
    "no_e2e_layout.dbc": (_edited(" SG_ E2E_Counter : 16|8@1+ (1,0) [0|255] \"\" Plant\n", ""), "lacks the E2E layout"),
    "binary.dbc": (bytes(range(256)) * 64, "cannot load DBC"),
    "empty.dbc": ("", "cannot load DBC"),
    "many_messages.dbc": (_many_messages(2000), "message Extra0 lacks the E2E layout"),
    "huge.dbc": (BASE + 'CM_ "' + "x" * DBC_SIZE_LIMIT + '";\n', "larger than 8 MiB"),
}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    running = {}
    for name, (content, _) in HOSTILE.items():
        path = folder / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        running[name] = subprocess.Popen([sys.executable, "-m", "hydrahil", "plant", "-i", "virtual", "--dbc",
                                          str(path), "--duration", "0.2"], stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True)
    return {name: (process, *process.communicate(timeout=120)) for name, process in running.items()}


@pytest.mark.parametrize("name", HOSTILE)
def test_hostile_dbc_is_refused_in_one_line(outcomes, name):
    process, stdout, stderr = outcomes[name]
    assert not stdout  # refused before any run
    assert_one_line_error(subprocess.CompletedProcess(name, process.returncode, stdout, stderr), HOSTILE[name][1])
