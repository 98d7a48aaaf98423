"""The domain-free core: blocks, sampled systems, the engine, emitters.

Nothing here knows the two-mass drive: the plant, the controllers and the
scenarios come in through the arguments, and no module of ``core``
imports one of the layers above it (``tests/test_layers.py`` reads the
imports). One job a module:

* :mod:`.blocks`: :class:`~.blocks.Kernel`, :class:`~.blocks.BlockSystem`,
  :class:`~.blocks.ParamSpec`, the parameter checks and ``jit``;
* :mod:`.sampled`: :class:`~.sampled.SampledSystem` and
  :func:`~.sampled.sampled`, a block run at a sample period;
* :mod:`.engine`: a loop's structure, its generated compiled code, the
  integrators and the sample schedule;
* :mod:`.ctranslate`, :mod:`.export`, :mod:`.sil`, :mod:`.fmu`: a sampled
  controller's kernels as C, the controller as a C pair, compiled and run
  in the loop (software in the loop), as an FMU;
* :mod:`.cachedir`, :mod:`.files`: the cache folder, whole-or-nothing
  writes.
"""
