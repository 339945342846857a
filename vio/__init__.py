"""A visual-inertial odometry on a sequence's own tracks and IMU: a GTSAM fixed-lag smoother (``vio.estimator``),
its inputs (``vio.inputs``), initialisation (``vio.init``), the ``vio`` sparse-depth source (``vio.source``) and
its report (``vio.report``, ``vio.metrics``). It reads sequences through ``sim``'s reader and knows nothing of
training or evaluation.

The ``vio`` source joins sim's depth-source table by its path (nothing heavy is imported until a ``vio`` set is
made): through the ``visynth.depth_sources`` entry point (pyproject.toml) in any process, and here when the
package is imported. So sim never imports the VIO.
"""

from visynth.sim.sparse.depth import DEPTH_SOURCES

DEPTH_SOURCES.register("vio", "visynth.vio.source:DEPTH_SOURCE")
