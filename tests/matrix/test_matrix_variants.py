"""Matrix variants (:func:`hydrahil.matrix.variants.matrix_variant`) of a DBC whose physical
signal has no range: the coarser coding still spans what the original field codes."""
from __future__ import annotations

from pathlib import Path

import pytest

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.matrix.variants import matrix_variant

ORIGINAL = " SG_ ValveCommand : 24|16@1- (0.01,0) [-100|100]"
WITHOUT_RANGE = " SG_ ValveCommand : 24|16@1- (0.01,0) [0|0]"    # cantools: minimum, maximum None


@pytest.fixture
def no_range_matrix(tmp_path: Path) -> MatrixCodec:
    text = Path(VALVE_CYLINDER.dbc).read_text()
    assert ORIGINAL in text
    path = tmp_path / "valve_cylinder_no_range.dbc"
    path.write_text(text.replace(ORIGINAL, WITHOUT_RANGE))
    codec = MatrixCodec(path)
    assert codec.signal("ValveCommand").minimum is None
    return codec


@pytest.mark.parametrize("factor", [0.5, 2.0, 10.0])
def test_variant_of_a_signal_without_range_codes_the_original_field(no_range_matrix, factor):
    variant = matrix_variant(no_range_matrix, factor)
    signal = variant.signal("ValveCommand")
    assert signal.scale == pytest.approx(0.01 * factor)
    largest = (2 ** (signal.length - 1) - 1) * signal.scale     # signed: the largest coded value [%]
    assert largest >= 327.67 - signal.scale                     # the original field's largest [%]
    message = variant.database.get_message_by_name("ValveCommandFrame")
    decoded = message.decode(message.encode({"E2E_CRC": 0, "E2E_Counter": 0, "ValveCommand": -320.0}))
    assert decoded["ValveCommand"] == pytest.approx(-320.0, abs=signal.scale)


def test_variant_keeps_the_dbc_range_where_there_is_one():
    codec = MatrixCodec(VALVE_CYLINDER.dbc)
    signal = matrix_variant(codec, 2.0).signal("ValveCommand")
    assert signal.length == 15     # 200 % / 0.02 % = 10^4 steps: 14 bits, and one for the sign
