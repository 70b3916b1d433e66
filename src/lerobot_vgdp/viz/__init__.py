"""``vgdp-viz``: what VGDP sees, in rerun (LeRobot's viewer library, the optional ``viz`` extra).

- :mod:`.sources` turns dataset frames (optionally with a checkpoint) or live simulator steps into
  :class:`~.sources.VizFrame` objects, the cloud computed by the very preprocessor the policy uses;
- :mod:`.recording` logs them to a rerun recording (file, spawned viewer or gRPC/web server).

Importing this package does not import rerun: only :mod:`.recording` does, so that a missing extra fails with a
message naming it.
"""
