"""Build hook: the data packages ``exo_drake.data.*`` (the repository's ``models/``,
``diagrams/`` and ``analysis/`` folders, mapped in ``pyproject.toml``) carry only their data
files; the scripts beside the YAMLs are examples to read, not modules of the installed package."""

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyDataOnly(build_py):
    def find_package_modules(self, package, package_dir):
        if package.startswith("exo_drake.data"):
            return []
        return super().find_package_modules(package, package_dir)


setup(cmdclass={"build_py": BuildPyDataOnly})
