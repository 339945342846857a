"""One import namespace, ``visynth.*``, over the top-level folders the design card names (docs/design.md §2):
``sim/`` installs and imports as ``visynth.sim``, and so on; only ``visynth`` lands in site-packages. Everything
else about the project is in pyproject.toml."""

from setuptools import find_packages, setup

FOLDERS = ["base", "scenes", "sim", "imu_synth", "vio", "training", "eval", "demo"]  # each installs as visynth.<folder>

subpackages = find_packages(include=[pattern for f in FOLDERS for pattern in (f, f"{f}.*")])
setup(
    packages=["visynth", *(f"visynth.{name}" for name in subpackages)],
    package_dir={"visynth": "visynth", **{f"visynth.{f}": f for f in FOLDERS}},
)
