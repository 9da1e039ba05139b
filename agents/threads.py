"""torch on one thread, where its own thread pool would only compete for the cores.

On a CPU, torch runs an operator on a pool of threads (by default one per core) whose
idle threads keep spinning for a while after each operator. Work that needs those cores
in between then waits for them:

* the Bayesian-optimisation baseline fits a GP of a few points, which gains nothing from
  more threads; on a busy machine their contention made every fit ten times slower;
* training steps its sessions on threads (the batched env) between the policy's
  forward passes: with torch's pool spinning on the other core, two sessions ran no
  faster than one after the other (README, *Performance*).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run torch on one thread inside the block; its previous count after it."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
