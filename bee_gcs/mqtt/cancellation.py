"""Cancellation that Python 3.11's asyncio can lose, and the two workarounds the bridge needs."""

from __future__ import annotations

import asyncio


def honour_cancellation() -> None:
    """Raise CancelledError if this task was asked to stop but did not hear it.

    Python 3.11's asyncio.wait_for (which aiomqtt awaits on) can swallow a
    cancellation that races with its result; the request stays pending.
    """
    task = asyncio.current_task()
    if task is not None and task.cancelling():
        raise asyncio.CancelledError


async def first_to_fail(*tasks: asyncio.Task[None]) -> None:
    """Wait until one task ends, cancel and await the others, re-raise the first one's error.

    Not a TaskGroup: in Python 3.11 a child's failure while the group waits to exit
    leaves the parent task's cancellation count raised for good (fixed in 3.12), which
    would hide a real cancellation from the bridge's `run`.
    """
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.wait(tasks)
    for task in done:
        task.result()
