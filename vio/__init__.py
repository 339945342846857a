"""A visual-inertial odometry on a sequence's own tracks and IMU: a GTSAM fixed-lag smoother (``vio.estimator``),
its inputs (``vio.inputs``), initialisation (``vio.init``), the ``vio`` sparse-depth source (``vio.source``) and
its report (``vio.report``, ``vio.metrics``). It reads sequences through ``sim``'s reader and knows nothing of
training or evaluation."""
