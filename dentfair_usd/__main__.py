"""``python -m dentfair_usd``: the ``dentfair`` command line."""

from .cli import main

if __name__ == "__main__":
    main()
