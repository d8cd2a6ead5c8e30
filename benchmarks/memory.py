"""Peak memory of a process and everything it spawned, sampled from /proc (Linux) by a thread.

``ru_maxrss`` reports one process only; an atlas's memory is its host process (the result
grids) plus each worker (its compiled programs), so the tree is summed at each sample."""

import threading
from pathlib import Path


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _tree(pid: int) -> list[int]:
    pids, todo = [], [pid]
    while todo:
        p = todo.pop()
        pids.append(p)
        todo += _children(p)
    return pids


def _rss_and_maps(pid: int) -> tuple[int, int]:
    """(resident bytes, memory-map count) of one process; (0, 0) once it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        maps = Path(f"/proc/{pid}/maps").read_bytes().count(b"\n")
    except OSError:
        return 0, 0
    kib = next((int(line.split()[1]) for line in status.splitlines() if line.startswith("VmRSS:")), 0)
    return 1024 * kib, maps


class TreeMemory:
    """``with TreeMemory(pid) as m: ...`` samples the process tree of ``pid`` every
    ``interval`` seconds; afterwards ``m.peak_total`` (bytes, summed over the tree),
    ``m.peak_process`` (bytes, the largest single process), ``m.peak_maps`` (most memory maps
    of one process) and ``m.peak_processes`` (most processes at once)."""

    def __init__(self, pid: int, interval: float = 0.5):
        self.pid, self.interval = pid, interval
        self.peak_total = self.peak_root = self.peak_process = self.peak_maps = self.peak_processes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self):
        rows = [_rss_and_maps(p) for p in _tree(self.pid)]
        self.peak_root = max(self.peak_root, rows[0][0])
        rows = [r for r in rows if r[0]]
        if rows:
            self.peak_total = max(self.peak_total, sum(r[0] for r in rows))
            self.peak_process = max(self.peak_process, max(r[0] for r in rows))
            self.peak_maps = max(self.peak_maps, max(r[1] for r in rows))
            self.peak_processes = max(self.peak_processes, len(rows))

    def _run(self):
        while not self._stop.wait(self.interval):
            self._sample()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def line(self) -> str:
        gib = 2.0**30
        return (
            f"peak RSS {self.peak_total / gib:.2f} GiB summed over {self.peak_processes} processes "
            f"(the first process {self.peak_root / gib:.2f} GiB; largest {self.peak_process / gib:.2f} GiB; "
            f"most memory maps of one process {self.peak_maps}), "
            f"sampled every {self.interval:g} s"
        )
