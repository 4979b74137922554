"""``python -m jumpcli``: the same command line as the ``jumpcli`` script."""

from jumpcli.cli import main

if __name__ == "__main__":
    main()
