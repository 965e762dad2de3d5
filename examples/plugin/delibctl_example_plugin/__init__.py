"""An example delibctl plugin: ``specular`` (a predictor) and ``greedy`` (a learning selector)."""
