"""The valve cylinder guards its command as the other plants do: clipped or refused, counted."""
import math

from hydrahil.plants.valve_cylinder import ValveCylinderPlant


def test_out_of_range_command_is_clipped_and_non_finite_closes_the_spool():
    plant = ValveCylinderPlant()
    plant.apply_command({"ValveCommand": 300.0})
    assert plant.xv_cmd == plant.params.xv_max and plant.guard.saturated["ValveCommand"] == 1
    plant.apply_command({"ValveCommand": math.nan})
    assert plant.xv_cmd == 0.0 and plant.guard.rejected["ValveCommand"] == 1
    plant.advance(1e-3)                                   # a NaN command no longer poisons the state
    assert all(math.isfinite(s) for s in plant.state) and plant.guard.total == 2
