"""`python -m morpho` and the `morpho` command.

The commands are imported only once `main` runs, so that Ctrl-C at any moment, even while the
modules load, exits with status 130 and one line, never a traceback.
"""

from __future__ import annotations

import _thread
import signal
import sys
import threading
import warnings

#: Whether `_interrupt_once` has disarmed Ctrl-C (SIG_IGN): only then may a swallowed
#: interrupt re-arm it (other code sets SIG_IGN for its own reasons).
_disarmed = False


def _interrupt_once(signum: int, frame: object) -> None:
    """SIGINT: KeyboardInterrupt once (one line, exit 130); later ones are ignored, so that a
    second Ctrl-C while the first is being handled is never a traceback."""
    global _disarmed
    from .runfolder import deferred  # loaded by then: the commands are

    if deferred(signum):
        return
    _disarmed = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


#: Seconds after which a swallowed interrupt is delivered again (`_rearm_swallowed`).
_REDELIVERY_DELAY = 0.05


def _rearm_swallowed(unraisable: sys.UnraisableHookArgs) -> None:
    """sys.unraisablehook: a KeyboardInterrupt (or `runfolder.Terminated`, SIGTERM's) raised
    inside a callback whose exceptions Python swallows (a weakref's, a finaliser; e.g.
    importlib's module-lock callback during a lazy import) would be lost: nothing is printed,
    Ctrl-C is re-armed if `_interrupt_once` had disarmed it, and the signal is delivered again
    from a daemon thread, to whatever handles it now, so that it lands outside the callback.
    Nothing while the interpreter shuts down. Any other unraisable exception is reported as by
    default."""
    global _disarmed
    kind = unraisable.exc_type
    if kind is None or not issubclass(kind, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)
        return
    if sys.is_finalizing():
        return
    from .runfolder import Terminated  # loaded by then: the commands are

    signum = signal.SIGTERM if issubclass(kind, Terminated) else signal.SIGINT
    if signum == signal.SIGINT and _disarmed and signal.getsignal(signum) is signal.SIG_IGN:
        _disarmed = False
        signal.signal(signal.SIGINT, _interrupt_once)
    # 50 ms later: this hook has long returned (an interrupt inside it would be lost too).
    again = threading.Timer(_REDELIVERY_DELAY, _thread.interrupt_main, args=(signum,))
    again.daemon = True
    again.start()


def main() -> None:
    """The `morpho` command. A SIGINT while the commands are imported is held back, not raised
    mid-import (`runfolder.interrupts_deferred`: a KeyboardInterrupt inside importlib's
    callbacks is swallowed, and the command would run on); once they are imported, it exits
    130 with one line, as one recorded while the package itself was imported does. Everything
    from the first handler on is inside the `try`."""
    try:
        from . import _STARTUP_SIGNALS
        from .runfolder import interrupts_deferred

        signal.signal(signal.SIGINT, _interrupt_once)
        sys.unraisablehook = _rearm_swallowed
        # A blown-up trial's arithmetic warns (overflow, 0/0); the result flags the blow-up.
        warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"morpho(\.|$)")
        with interrupts_deferred():
            from .cli import main as run
        if _STARTUP_SIGNALS:  # Ctrl-C while the package was imported
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            raise KeyboardInterrupt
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
