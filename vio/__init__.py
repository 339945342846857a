"""A visual-inertial odometry on a sequence's own tracks and IMU: a GTSAM fixed-lag smoother (``vio.estimator``),
its inputs (``vio.inputs``), initialisation (``vio.init``), the ``vio`` sparse-depth source (``vio.source``) and
its report (``vio.report``, ``vio.metrics``). It reads sequences through ``sim``'s reader and knows nothing of
training or evaluation.

Importing the package adds the ``vio`` source to sim's depth-source table (by its path: nothing heavy is
imported until a ``vio`` set is made), so sim never imports the VIO. The ``visynth`` command imports it.
"""

from visynth.sim.sparse.depth import DEPTH_SOURCES

DEPTH_SOURCES.register("vio", "visynth.vio.source:DEPTH_SOURCE")
