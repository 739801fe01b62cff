"""A device's precomputed packer gives the bytes of RawLayout.pack of the clipped raw fields, out of range too."""
import numpy as np

from hydrahil.devices.aux_valve import RawLayout, matrix_messages


def test_the_packer_clips_each_field_as_raw_does_on_both_sides():
    layout = RawLayout(matrix_messages()["POS00"])
    pack = layout.packer(("Position", "Velocity"), ("SensorStatus",))
    rng = np.random.default_rng(3)
    for position, velocity in [*rng.normal(0.0, 1e4, (400, 2)).tolist(), [0.0, 0.0], [-1e9, 1e9], [1e9, -1e9]]:
        for status in (0, 1, 3):
            expected = layout.pack({"Position": layout.raw("Position", position),
                                    "Velocity": layout.raw("Velocity", velocity), "SensorStatus": status})
            assert pack(position, velocity, status) == expected
