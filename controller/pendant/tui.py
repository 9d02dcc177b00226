"""The interactive pendant on prompt_toolkit: a status toolbar, history and completion, and the
controller stepping in real time between keystrokes."""

from __future__ import annotations

import asyncio
import time

from vrc.controller.pendant.session import COMMANDS, PendantSession

__all__ = ["run_interactive"]

_REALTIME_SLICE = 0.02  # s of wall time between two controller slices


async def _controller_clock(session: PendantSession, stop: asyncio.Event, commands=None,
                            web=None) -> None:
    """Advance the controller's virtual clock at the pace of the wall clock; carry out the
    lines of the web pendant (``commands``) between slices, as typed lines."""
    last = time.perf_counter()
    while not stop.is_set():
        await asyncio.sleep(_REALTIME_SLICE)
        for _origin, line in (commands.drain() if commands is not None else ()):
            reply = session.execute(line)
            print(f"vrc> {line}   (web)\n{reply}", end="" if reply.endswith("\n") else "\n")
            web.show(line, reply)
        now = time.perf_counter()
        # never try to catch up more than 0.1 s at once (the machine may be slow)
        session.advance(min(now - last, 0.1))
        last = now


async def _main(session: PendantSession, commands=None, web=None) -> None:
    from prompt_toolkit import PromptSession
    from prompt_toolkit.completion import WordCompleter
    from prompt_toolkit.history import InMemoryHistory
    from prompt_toolkit.patch_stdout import patch_stdout

    words = [*COMMANDS, "on", "off", "base", "tool", "start", "stop", "end", "cycles", "MOVE",
             "MOVEFLY", "JOINT", "LINEAR", "CIRCULAR", "TO", "$DOUT", "$DIN", "J1", "J2", "J3",
             "J4", "J5", "J6", "X", "Y", "Z", "RX", "RY", "RZ"]
    prompt = PromptSession(history=InMemoryHistory(),
                           completer=WordCompleter(words, ignore_case=True),
                           bottom_toolbar=lambda: session.status_line(),
                           refresh_interval=0.2)
    stop = asyncio.Event()
    clock = asyncio.create_task(_controller_clock(session, stop, commands, web))
    try:
        with patch_stdout():
            while True:
                try:
                    line = await prompt.prompt_async("vrc> ")
                except (EOFError, KeyboardInterrupt):
                    break
                reply = session.execute(line)
                if reply:
                    print(reply, end="")
                if web is not None:
                    web.show(line, reply)
                if line.strip().lower() in ("quit", "exit"):
                    break
    finally:
        stop.set()
        await clock


def run_interactive(session: PendantSession, commands=None, web=None) -> int:
    """Run the pendant on the terminal until ``quit`` or Ctrl-D; ``commands`` is the web
    pendant's :class:`~controller.view.web_pendant.CommandQueue` (``web`` shows replies)."""
    asyncio.run(_main(session, commands, web))
    return 0
