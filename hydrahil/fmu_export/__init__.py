"""hydrahil's plants as FMI co-simulation FMUs (``hydrahil export-fmu``).

The export describes a drive's plant as FMU variables (:mod:`.describe` into an
:class:`~.interface.PlantInterface`), writes it with pythonfmu3 (FMI 3.0) or pythonfmu
(FMI 2.0) (:mod:`.builder`) and adds the unit definitions (:mod:`.model_description`).
Inside the FMU, :class:`~.exported_plant.ExportedPlant` runs the plant's own
``advance`` on each ``doStep``; the FMU carries the plant modules it imports.
"""
