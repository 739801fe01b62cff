"""Build step that ships the CAN matrices of ``dbc/`` inside the package as ``hydrahil/dbc``.

``dbc/`` stays the one source of the matrices at the top of the repository (MANIFEST.in
puts it in the sdist); every non-editable build copies its ``*.dbc`` files next to the
code, where :mod:`hydrahil.drives` finds them with :mod:`importlib.resources`. Editable
installs read ``dbc/`` in place. Everything else is declared in pyproject.toml.
"""
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DBC_SOURCE = Path(__file__).resolve().parent / "dbc"


class BuildPyWithMatrices(build_py):
    """``build_py`` that also copies ``dbc/*.dbc`` to ``hydrahil/dbc/`` in the build tree."""

    def run(self):
        super().run()
        if self.editable_mode:
            return
        matrices = sorted(DBC_SOURCE.glob("*.dbc"))
        if not matrices:
            raise SystemExit(f"error: no CAN matrices in {DBC_SOURCE}")
        target = Path(self.build_lib, "hydrahil", "dbc")
        self.mkpath(str(target))
        for matrix in matrices:
            self.copy_file(str(matrix), str(target / matrix.name))


setup(cmdclass={"build_py": BuildPyWithMatrices})
