"""The ``visynth`` command's entry (``visynth.cli``): it sits at the top of the dependency picture."""
