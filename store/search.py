"""The common-design search: its data in DuckDB, its index and stages in numpy (engine/solutions.py).

docs/design.md §7 gives the definitions, docs/search.md the stages. This module reads each solved
part's admissible labelings from the view ``labelings`` of a search connection
(statement solve_labels in store/sql/solve.sql: one part at a time, admissible under this solve's eps_d),
indexes them (engine.probe.PartIndex), runs engine.solutions.search and turns its chains
into SearchWitness rows (part, grasp, labeling, contacts, stored Q, features).

search_connection is an in-memory DuckDB connection with a TEMP view ``labelings`` over
the shard files that solve snapshotted (hard links in the search's own folder
``<project>/.tmp-duckdb/<pid>-<n>/``, made while the catalog was open): the catalog is
closed during the search, an add-part may commit or replace a part meanwhile, and the
search still reads the files as they were. DuckDB spills to that folder above its
memory limit (GRIPDESIGN_SOLVE_MEMORY: '4GB', '30%'; default 50 % of RAM); the folder is
removed when the search ends.
"""
from __future__ import annotations

import contextlib
import itertools
import math
import os
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import duckdb
import numpy as np

from gripdesign.engine.errors import GripError
from gripdesign.store.locks import duckdb_threads
from gripdesign.store.statements import run_statement

MEMORY_ENV = "GRIPDESIGN_SOLVE_MEMORY"  # the search connection's DuckDB memory_limit ('4GB', '30%')
DEFAULT_MEMORY = "50%"  # of the RAM DuckDB detects: room for the verification and for other processes
TMP_DIR = ".tmp-duckdb"  # <project>/.tmp-duckdb/<pid>-<n>/: the search's spill files, removed after it
_SEARCHES = itertools.count()  # numbers this process's spill folders


def memory_limit() -> str:
    """The search connection's DuckDB memory_limit: $GRIPDESIGN_SOLVE_MEMORY, else DEFAULT_MEMORY."""
    return os.environ.get(MEMORY_ENV, "").strip() or DEFAULT_MEMORY


def _sweep_stale(base) -> None:
    """Remove spill folders <pid>-<n> of processes that are gone (a killed solve's leftovers)."""
    for d in sorted(base.glob("*-*")) if base.is_dir() else []:
        pid = d.name.split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:  # another user's live process
            pass


@contextlib.contextmanager
def search_space(root):
    """A folder ``root/.tmp-duckdb/<pid>-<n>/`` of this search (its snapshot links and spill files),
    removed on exit with .tmp-duckdb itself once empty; first removes those of dead processes."""
    base = root / TMP_DIR
    _sweep_stale(base)
    tmp = base / f"{os.getpid()}-{next(_SEARCHES)}"
    try:
        tmp.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GripError(f"cannot create the solve's spill folder {TMP_DIR} ({exc.strerror or exc})", root) from None
    try:
        yield tmp
    finally:
        _remove_spill(tmp)


@contextlib.contextmanager
def search_connection(root, view_sql: str, folder=None):
    """An in-memory DuckDB connection whose TEMP view ``labelings`` is ``view_sql``.

    Spills to ``folder`` (default: a search_space of its own) above memory_limit().
    GripError on a bad memory limit.
    """
    with contextlib.ExitStack() as stack:
        tmp = folder if folder is not None else stack.enter_context(search_space(root))
        limit = memory_limit()
        try:
            con = duckdb.connect(config={"threads": duckdb_threads(), "memory_limit": limit, "temp_directory": str(tmp),
                                         "preserve_insertion_order": False})
        except duckdb.Error as exc:
            raise GripError(f"{MEMORY_ENV}={limit!r} is not a DuckDB memory limit such as '4GB' or '30%' "
                            f"({str(exc).splitlines()[0]})") from None
        try:
            run_statement(con, "create_temp_view", view="labelings", body=view_sql)
            yield con
        finally:
            with contextlib.suppress(duckdb.Error):
                con.close()


def _remove_spill(tmp) -> None:
    """Remove a search's spill folder, and .tmp-duckdb once no other search uses it."""
    shutil.rmtree(tmp, ignore_errors=True)
    with contextlib.suppress(OSError):
        tmp.parent.rmdir()


def best_labelings(con, part_id: int, n: int) -> list[tuple]:
    """The ``n`` labelings of highest stored Q of a part (statement solve_best): grasp_id, perm, c1..c3, Q, features."""
    return run_statement(con, "solve_best", {"part_id": part_id, "n": n}).fetchall()


def generations(con, part_ids: list[int]) -> list[tuple]:
    """(part_id, generation) of the solved parts (statement solve_generations): a solve stores its designs only
    if these are unchanged at its end."""
    return run_statement(con, "solve_generations", {"part_ids": part_ids}).fetchall()


@dataclass(frozen=True)
class LabelRow:
    """One part's labeling in a witness: contact ids in labeling (finger) order."""

    part_id: int
    grasp_id: int
    perm: int
    contacts: tuple[int, int, int]
    q: float
    features: np.ndarray  # (9,) rad / mm, theta in (-pi, pi]


@dataclass(frozen=True)
class SearchWitness:
    """A taking-part pivot grasp and its witness solution."""

    pivot_grasp: int
    score: float  # worst-part stored Q of the witness
    rows: dict[int, LabelRow]  # part_id -> chosen labeling
    lo: np.ndarray  # (9,) final hull (theta: arc start)
    hi: np.ndarray  # (9,) (theta: arc end)

    @property
    def configuration(self) -> np.ndarray:
        """Centre ``(9,)`` of the intersection of the tolerance boxes."""
        from gripdesign.engine.match import hull_centre

        return hull_centre(self.lo[None], self.hi[None])[0]


@dataclass
class SearchStats:
    labels: dict = field(default_factory=dict)  # part_id -> admissible labelings
    reduced: dict = field(default_factory=dict)  # part_id -> after the pairwise reduction (the pivot's shrinks)
    rounds: list = field(default_factory=list)  # (stage, pivot grasps tried, taking, undecided after)
    max_states: int = 0  # most search states held at once
    max_candidates: int = 0  # most labelings listed for one state
    stages: dict = field(default_factory=dict)  # seconds: load (read and index), reduce, greedy, exhaustive
    seconds: float = 0.0


class SearchResult:
    """A search's outcome: ``part_ids`` (search order, pivot first), ``pivot``, ``stats``, and the
    witnesses, one per taking pivot grasp sorted by pivot grasp: as arrays (``grasps (k,)``,
    ``scores (k,)``, ``configurations()`` (k, 9)) and, built when asked, as SearchWitness objects
    (``witness(i)``, ``witnesses``)."""

    def __init__(self, part_ids: tuple, pivot: int, chains, data: list, stats: SearchStats):
        self.part_ids, self.pivot, self.stats = tuple(part_ids), pivot, stats
        self.grasps, self.scores = chains.grasp, chains.score
        self._chains, self._cols, self._all = chains, _columns(chains, data), None

    def __len__(self) -> int:
        return len(self.grasps)

    def configurations(self) -> np.ndarray:
        """Centres ``(k, 9)`` of the witnesses' box intersections."""
        from gripdesign.engine.match import hull_centre

        return hull_centre(self._chains.lo, self._chains.hi) if len(self) else np.zeros((0, 9))

    def witness(self, i: int) -> SearchWitness:
        ch = self._chains
        return SearchWitness(int(ch.grasp[i]), float(ch.score[i]), _Rows(self._cols, i), ch.lo[i], ch.hi[i])

    @property
    def witnesses(self) -> list[SearchWitness]:
        if self._all is None:
            self._all = [self.witness(i) for i in range(len(self))]
        return self._all


@dataclass(frozen=True)
class PartData:
    """One part's admissible labelings as arrays (rows sorted by grasp_id, perm) and their index."""

    part_id: int
    grasp: np.ndarray  # (n,) i8
    perm: np.ndarray  # (n,) i1
    contacts: np.ndarray  # (n, 3) i4, labeling order
    index: object  # engine.probe.PartIndex over (features, q)


_COLS = ("grasp_id", "perm", "c1", "c2", "c3", "q", "g1", "g2", "d", "p1", "p2", "p3", "t1", "t2", "t3")


def load_part(con, part_id: int, tol) -> PartData:
    """Part ``part_id``'s labelings admissible under ``tol.eps_d``, read from view ``labelings``."""
    from gripdesign.engine.probe import PartIndex

    t = run_statement(con, "solve_labels", {"part_id": int(part_id), "eps_d": tol.eps_d, "pi": math.pi}).fetchnumpy()
    feats = np.empty((len(t["q"]), 9))
    for k, c in enumerate(_COLS[6:]):
        feats[:, k] = t[c]
    contacts = np.stack([np.asarray(t[c], np.int32) for c in ("c1", "c2", "c3")], axis=1).reshape(-1, 3)
    index = PartIndex(feats, np.asarray(t["q"], np.float64), tol)
    return PartData(int(part_id), np.asarray(t["grasp_id"], np.int64), np.asarray(t["perm"], np.int8), contacts,
                    index)


def choose_pivot(parts: list[dict]) -> int:
    """part_id of the part with the fewest grasps, ties lowest part_id (docs/design.md §7)."""
    return min(parts, key=lambda p: (int(p["n_grasps"]), int(p["part_id"])))["part_id"]


def search_common(con, parts: list[dict], tol, progress=None, loaded: dict | None = None,
                  greedy: bool = True) -> SearchResult:
    """Every pivot grasp taking part in a solution over ``parts``, with its witness.

    ``con`` a DuckDB connection with view/table ``labelings``; ``parts`` rows with
    ``part_id`` and ``n_grasps``; ``tol`` the tolerances (eps_d relative, angles rad).
    ``progress(stage: str, decided: int, total: int)`` counts the pivot grasps decided.
    ``loaded``: part_id -> PartData already read with these tolerances (filled in here, so
    later searches over subsets reuse it). ``greedy=False``: the exhaustive stage only (tests).
    """
    from gripdesign.engine.solutions import search

    t0 = time.perf_counter()
    loaded = {} if loaded is None else loaded
    pivot = choose_pivot(parts)
    ids = [pivot] + sorted(int(p["part_id"]) for p in parts if p["part_id"] != pivot)
    tick = progress or (lambda *a: None)
    for k, pid in enumerate(ids):
        tick("load", k, len(ids))
        if pid not in loaded:
            loaded[pid] = load_part(con, pid, tol)
    t_load = time.perf_counter() - t0
    data = [loaded[pid] for pid in ids]
    chains, order, st = search(data[0].grasp, [d.index for d in data], tol, progress=progress, greedy=greedy)
    stats = SearchStats(labels={d.part_id: d.index.n for d in data}, rounds=st.rounds, max_states=st.max_states,
                        max_candidates=st.max_candidates, stages={"load": t_load, **st.seconds})
    stats.reduced = {**stats.labels, pivot: st.alive}
    stats.seconds = time.perf_counter() - t0
    return SearchResult(tuple([pivot] + [ids[j] for j in order]), pivot, chains, data, stats)


class _Rows(Mapping):
    """A witness's rows (part_id -> LabelRow), built from the search's arrays when first read."""

    __slots__ = ("_cols", "_i", "_built")

    def __init__(self, cols: list, i: int):
        self._cols, self._i, self._built = cols, i, None

    def _get(self) -> dict:
        if self._built is None:
            i = self._i
            self._built = {pid: LabelRow(pid, int(g[i]), int(perm[i]), tuple(int(c) for c in con[i]), float(q[i]),
                                         f[i]) for pid, g, perm, con, q, f in self._cols}
        return self._built

    def __getitem__(self, pid):
        return self._get()[pid]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._cols)


def _columns(ch, data: list[PartData]) -> list:
    """Per part (in ``data`` order) the witnesses' part_id, grasp, perm, contacts, Q and features."""
    cols = []
    for j, d in enumerate(data):
        r = ch.rows[:, j]
        cols.append((d.part_id, d.grasp[r], d.perm[r], d.contacts[r], d.index.q[r], d.index.features[r]))
    return cols
