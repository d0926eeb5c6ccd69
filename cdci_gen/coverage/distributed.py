"""The Dask distributed executor of a coverage campaign (optional extra ``distributed``).

Each chunk of runs is one task (``Client.submit(run, campaign, runs)``, ``run``
the campaign's chunk runner, passed in so that this module imports nothing
of the campaign's):
the campaign description and a range go out, a small tally comes back. A
worker builds the campaign's fixed parts once (its predictor compiled from
the shared cache) and keeps them for its next chunks. Chunks complete in any
order; their tallies are summed in chunk order, so the report equals the
local executor's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from cdci_gen.coverage.statistics import Tally
from cdci_gen.errors import ScenarioError


def map_chunks(
    run: Callable[[Any, range], Tally],
    campaign: Any,
    chunks: list[range],
    *,
    jobs: int = 2,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Tally]:
    """Run every chunk on Dask; their tallies in chunk order.

    Parameters
    ----------
    run : callable
        ``run(campaign, runs) -> Tally``, a module-level function (workers
        import it by name): :func:`cdci_gen.coverage.campaign.run_chunk`.
    campaign : cdci_gen.coverage.campaign.Campaign
    chunks : list of range
    jobs : int
        Workers of the ``LocalCluster`` started when no ``scheduler`` is given
        (one thread each: the work is CPU-bound Python and C).
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    progress : callable, optional
        Called with the number of runs of each chunk as it completes.

    Raises
    ------
    ScenarioError
        Dask distributed is not installed.
    """
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as error:
        raise ScenarioError(
            'the dask executor needs Dask distributed: pip install "cdci-gen[distributed]"'
        ) from error
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [
            client.submit(run, campaign, chunk, key=f"coverage-{k}", pure=False)
            for k, chunk in enumerate(chunks)
        ]
        position = {future.key: k for k, future in enumerate(futures)}
        parts: list[Tally | None] = [None] * len(chunks)
        for future in as_completed(futures):
            k = position[future.key]
            parts[k] = future.result()
            if progress is not None:
                progress(len(chunks[k]))
        return [part for part in parts if part is not None]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
