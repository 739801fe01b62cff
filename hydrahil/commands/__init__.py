"""The subcommands of ``hydrahil``, one module each (``hydrahil.commands.<name>``)."""
#: Every subcommand, in the order ``hydrahil --help`` lists them, with its one-line summary:
#: the top-level parser names them without importing their modules.
SUMMARIES = {
    "demo": 'closed loop on an in-process bus (no vcan, no root)',
    "plant": 'run the plant emulator node',
    "controller": 'run a controller node',
    "study": 'sweep bit rate, controller cycle and sensor resolution in lockstep',
    "sweep": 'many lockstep runs in parallel: parameters x faults x bit rates x cycles x seeds',
    "analyze": 'analyse a recorded bus (.log, .asc, .blf, .csv, .trc, .mf4, candump output)',
    "busload": 'print the bus load of a CAN matrix',
    "tune": 'robust-stability check and SCA / PSO gain searches',
    "matrix": 'check a CAN matrix (and a binding onto it) before a run',
    "export-fmu": "write a drive's plant as an FMU",
    "ctl": 'steer a running plant through its control socket (--control)',
    "monitor": 'terminal dashboard of a running bench started with --stream',
}
