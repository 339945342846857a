"""Monocular relative depth: the estimators behind one interface, and `visynth train-mono`, which trains
MidasNet_small with the MiDaS recipe. Nothing is re-exported here: import from the module that owns it.

Estimators (RGB, H x W x 3 uint8 -> relative inverse depth, H x W float32):

    estimator     the interface (``MonoEstimator``: ``label``, ``is_stand_in``, ``predict``), ``check_rgb``,
                  and inverse depth from another model's output kind
    spec          ``ESTIMATORS`` (one registry: NAME -> estimator class and its ``--mono`` option), the
                  ``--mono NAME[:VALUE]`` grammar (``MonoChoice``) and ``make_estimator``
    network       MidasNet_small (``MidasSmall``, ``MidasNetConfig``), ImageNet normalisation constants, and
                  MiDaS's inference transform (``predict_inverse_depth``)
    checkpoint    weights on disk: the official .pt, train-mono checkpoints, the baseline image they carry
    midas_small   ``midas_small``: MiDaS v2.1 small from `midas_v21_small_256.pt` or a train-mono checkpoint
    trained       ``visynth``: a `visynth train-mono` checkpoint of any encoder
    hf            ``hf``: a local Hugging Face transformers depth model folder (optional extra)
    pfm           PFM (Portable Float Map) read and write
    precomputed   ``precomputed``: a folder of depth maps from any external model (.npy / .pfm / .png)
    simulated     ``simulated``: an offline stand-in made from ground truth depth + instance ids

`visynth train-mono`:

    config        the config file's sections (``MonoTrainConfig``, ``MonoSource``, ``load_mono_config``)
    cache         one HDF5 file of RGB, target inverse depth and validity per source (``build_mono_cache``)
    augment       the photometric augmentation (exposure, saturation, sensor noise, blur)
    dataset       ``MonoFrames`` (crops, flips, network inputs) and the trivial baseline image
    datamodule    ``MonoDataModule``: caches, the weighted mix of sources, the baseline
    module        ``MonoModule``: the network, the SSI loss, aligned AbsRel in validation
    runner        ``run_mono_training``: the trainer, resume checks, the official-layout export

The recipe: the loss is the scale-and-shift-invariant loss in inverse depth (least squares, or the trimmed
median / MAD variant) + 0.5 x multiscale gradient matching over 4 scales (training.losses.ssi_loss); the data is
training.data.FrameSource for every source kind (visynth, tartanair, void, nyuv2), read depth-only; the trainer is
`visynth train`'s (training.trainer: Lightning, AMP on GPUs, DDP, checkpoints with the network under ``model.``,
resume).

Ground truth: inverse depth of pixels inside ``data.valid_range``. Pixels with no surface (depth 0) are left
out by default; a visynth source with ``no_surface: zero`` keeps them as inverse depth 0 (infinitely far),
which is how MiDaS treats sky. Only rendered data may do that: in real data (VOID, NYUv2) a 0 is a sensor
hole, not the sky.

The trivial baseline (eval-mono's comparison row) is the training set's mean inverse-depth image: every
training target, normalised by its median inverse depth, centre-cropped to ``data.train_size`` and averaged
per pixel over the frames where the pixel is valid. Checkpoints carry it (``checkpoint.BASELINE_KEY``).
"""
