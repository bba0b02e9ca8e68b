"""The analyst: language-model backends, training, chat and the VQA evaluation.

Modules: backend (the Backend interface and LocalBackend), openai_backend, default (the
shipped model and ``load_backend``), prompting, tokenizer, train, plants (a user's files
as plants), questions (reading a chat question), analyst (the session: items, prompts,
checked answers), chat (the terminal loop), evaluate, ablations, cli.

Everything here needs the ``[lm]`` extra (torch, transformers, TRL, PEFT, tokenizers).
"""
