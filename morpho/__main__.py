"""`python -m morpho` and the `morpho` command.

The commands are imported only once `main` runs, so that Ctrl-C at any moment, even while the
modules load, exits with status 130 and one line, never a traceback.
"""

from __future__ import annotations

import signal
import sys
import warnings


def _interrupt_once(signum: int, frame: object) -> None:
    """SIGINT: KeyboardInterrupt once (one line, exit 130); later ones are ignored, so that a
    second Ctrl-C while the first is being handled is never a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main() -> None:
    """The `morpho` command. Everything from the handler's installation on is inside the `try`:
    a SIGINT between the two (the default handler's KeyboardInterrupt, or ours) is one line too."""
    try:
        signal.signal(signal.SIGINT, _interrupt_once)
        from . import _STARTUP_SIGNALS

        if _STARTUP_SIGNALS:  # Ctrl-C while the package was imported
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            raise KeyboardInterrupt
        # A blown-up trial's arithmetic warns (overflow, 0/0); the result flags the blow-up.
        warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")
        from .cli import main as run

        status = run()
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("\ninterrupted", file=sys.stderr)
        status = 130
    if status == 130:  # a second Ctrl-C while the interpreter shuts down is no traceback either
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(status)


if __name__ == "__main__":
    main()
