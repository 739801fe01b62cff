"""The test FMUs as session-scoped fixtures, each built once per session (see :mod:`fmu_builders`)."""
from fmu_builders import (  # noqa: F401
    c_accumulator_fmu,
    c_cylinder_fmu,
    modelica_cylinder_fmi3_fmu,
    modelica_cylinder_fmu,
    python_amplifier_fmu,
    python_servo_valve_fmu,
    template_cylinder_fmu,
)
