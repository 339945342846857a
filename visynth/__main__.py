import sys

from visynth.cli import main

sys.exit(main())
