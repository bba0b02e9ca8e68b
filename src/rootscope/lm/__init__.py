"""The analyst: language-model backends, training, chat and the VQA evaluation.

Everything here needs the ``[lm]`` extra (torch, transformers, TRL, PEFT, tokenizers).
"""
