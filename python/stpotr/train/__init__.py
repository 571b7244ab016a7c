"""Training, fine-tuning and export, in PyTorch (``pip install "stpotr[train]"``): the model
(``model``), its frame and statistics (``frame``), the data (``dataset``, ``walks``,
``augmentation``), the checkpoint's score (``validation``), the loop (``train``), the per-frame
gains (``calibrate``), the baselines (``baselines``) and the weights file (``export``).
``stpotr finetune`` runs them on a folder of your recordings. Nothing here is imported by
``import stpotr``: the predictor needs only the Rust core."""
