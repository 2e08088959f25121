"""``python -m granular``: the command-line interface (see ``granular.cli``)."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
