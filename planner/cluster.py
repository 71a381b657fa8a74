"""Work on a Dask cluster: one way to connect, for the evaluation and for planning many fields."""

from __future__ import annotations


def dask_map(fn, items, address: str, error):
    """Yield fn(item) for each item, in the order they finish, computed on the Dask scheduler
    at ``address`` (``tcp://host:port``). error: the FieldplanError subclass raised when
    dask.distributed is missing or the scheduler cannot be reached."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise error("--scheduler needs dask.distributed: pip install 'fieldplan[dask]'") from None
    try:
        client = Client(address, timeout="5s")
    except (OSError, TimeoutError) as exc:
        raise error(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    try:
        for fut in as_completed(client.map(fn, list(items), pure=False)):
            yield fut.result()
    finally:
        client.close()
