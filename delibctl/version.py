"""The package's version, in a module of its own so that what records it (the store, summaries,
the CLI's --version) imports this and not the package's face, which hands the API on."""

__version__ = "0.1.0"
