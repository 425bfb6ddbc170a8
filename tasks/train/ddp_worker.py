"""torchrun entry point: `python -m tasks.train.ddp_worker DIR`.

Every rank trains on DIR's inputs (see tasks.train.handoff) in one process group; rank 0 writes
DIR's result file, the other ranks exit without writing anything.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tasks.train.distributed import process_group, torchrun_rank
from tasks.train.handoff import load_inputs, save_result
from tasks.train.loop import train_encoder


def main(argv: list[str]) -> int:
    rank = torchrun_rank()
    if len(argv) != 1 or rank is None:
        print("usage: torchrun ... -m tasks.train.ddp_worker DIR", file=sys.stderr)
        return 2
    workdir = Path(argv[0])
    data, config, progress = load_inputs(workdir)
    with process_group(rank, config.device):
        result = train_encoder(data, config, progress=progress and rank.rank == 0)
    if rank.rank == 0:
        save_result(workdir, result)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
