"""The sequence on disk (docs/design.md §4): the one writer and the one reader. Nothing is re-exported here:
import from the module that owns it.

    layout   where each file lives (``image_path``, ``depth_path``, ``seg_path``, ``META``, ``FORMAT_VERSION``)
    codec    the PNG encoder (``encode_png``, ``write_png``), ``write_npy``, ``read_image_file``
    meta     meta.json: ``write_meta``, ``read_meta``, ``update_meta`` (locked), ``config_hash``,
             ``package_versions``
    writer   ``FrameWriter`` (the frame-writer thread), ``write_frame``, ``frame_done``, ``write_poses``,
             ``clear_sequence``
    reader   ``load_sequence`` and ``Sequence`` (frames load lazily)

The folder:

    <seq>/image_left/000000_left.png         uint8 RGB
    <seq>/depth_left/000000_left_depth.npy   float32 planar depth, metres (0 = no surface)
    <seq>/seg_left/000000_left_seg.npy       int32 instance ids (0 = background; ids are in scene.json)
    <seq>/pose_left.txt                      TartanAir: tx ty tz qx qy qz qw per frame (NED world, x-forward body)
    <seq>/times.txt                          frame timestamps, seconds
    <seq>/trajectory.json                    the continuous spline every sensor samples
    <seq>/scene.json                         the scene description that was rendered
    <seq>/meta.json                          intrinsics, rates, seeds, full config, versions, status

Every file is written under a temporary name in its own folder and renamed into place (``base.io``), so a
file under its final name is always complete. ``meta.json`` says ``"status": "complete"`` only after every
frame is on disk; until then a re-run with the same config resumes, skipping finished frames. ``write_meta``
starts a sequence, ``update_meta`` is every later change of meta.json (a locked read-modify-write),
``clear_sequence`` removes one, and ``FrameWriter`` encodes and writes frames off the render thread.
The format, atomicity and resume guarantees: docs/sequences.md.
"""
