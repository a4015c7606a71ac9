"""The command line's old home, kept so that entry points and ``python -m sweeper.cli`` made by
earlier installs keep working: the commands live in ``sweeper.commands``."""

from sweeper.commands.app import app, main

__all__ = ["app", "main"]

if __name__ == "__main__":
    main()
