"""``python -m delibctl``: the command line, without installing the ``delibctl`` script."""

from delibctl.cli.app import main

if __name__ == "__main__":
    main()
