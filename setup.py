"""Ships ``config/*.yaml`` in the wheel as ``swarm_tools/configs`` package data (the rest of
the metadata is in pyproject.toml)."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithConfigs(build_py):
    """build_py, then the example configs copied next to ``swarm_tools/configs``."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / "swarm_tools" / "configs"
        target.mkdir(parents=True, exist_ok=True)
        for src in sorted(Path(__file__).resolve().parent.joinpath("config").glob("*.yaml")):
            shutil.copyfile(src, target / src.name)


setup(cmdclass={"build_py": BuildWithConfigs})
