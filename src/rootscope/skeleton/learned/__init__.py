"""The learned direction/density provider (paper Sec. III-A): a Point-Transformer-style network.

Needs torch (the ``lm`` extra); nothing here is imported by the skeleton path unless the
learned provider is asked for (``SkeletonConfig(provider="learned")``).

=============== ==============================================================
module          what
=============== ==============================================================
``config``      NetConfig, TrainConfig (no torch)
``model``       DirectionNet: invariant features, grouped vector attention, heads
``provider``    LearnedDirectionProvider, loading and saving weights + model card
``train``       the differentiable W-LBC and L_total, ``rootscope train-directions``
=============== ==============================================================
"""
