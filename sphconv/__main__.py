"""``python -m sphconv``: the ``sphconv`` command (see :mod:`sphconv.cli.main`), under that name."""
from sphconv.cli.main import main

if __name__ == "__main__":  # pragma: no branch - run as a module only
    main(prog_name="sphconv")
