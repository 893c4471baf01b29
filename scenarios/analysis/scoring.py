"""Offline scores of one recording, as in the paper's Table 2 and beyond.

Definitions (e1 = q - x_d per sample, from /joint_states and /ppc_controller/reference):

* ``rms_rad[i]`` = sqrt(mean_k e1_i(k)^2) over every sample of the run (the paper's E_i);
* ``rms_after_settling_rad[i]``: the same over t >= Ts;
* ``max_error_norm_after_settling_rad`` = max_{t >= Ts} |e1(t)|; ``ppb_satisfied``: that < gamma1
  and no divergence (None, "n/a": a run that ended before Ts without diverging);
* ``first_entry_s``: first t with |e1| < gamma1 (None if never);
* ``max_abs_effort_Nm[i]`` = max |u_i| and ``total_variation_Nm[i]`` = sum_k |u_i(k+1) - u_i(k)|
  of the commanded u (/effort_command);
* ``diverged_at_s``: stamp of the first sample whose state is non-finite or faster than the
  scenario's bound, else None.

Ts and gamma1 are the scenario's bound (:class:`scenarios.config.Bound`, the paper's PPB by
default), read from the recorded scenario: every controller of a scenario is judged against the
same bound, whatever its own gains. A recording whose scenario does not name its bound is not
scored (ValueError), never judged against a default.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graph_common import conventions as rc
from scenarios.config import Bound, Resolved, ScenarioError
from graph_common.formats.mcap_reader import iter_tapes, read_metadata
from puma_sim_node.plant import healthy_rows
from ppc_controller_node.base import PUMA560_TORQUE_LIMITS_NM
from graph_common.formats.cdr import DIAGNOSTICS_FIELDS

TOPICS = [rc.TOPIC_JOINT_STATES, rc.TOPIC_REFERENCE, rc.TOPIC_EFFORT_COMMAND,
          rc.TOPIC_APPLIED_EFFORT]


#: Samples per block of the scores' sums: a recording is scored a block at a time in memory
#: that does not grow with it, and arrays in memory by the same blocks (the same sums).
BLOCK = 1 << 16

#: Samples of a run kept for its figures: every stride-th (and the last), the stride the least
#: power of two that keeps at most twice this many.
FIGURE_POINTS = 4000

#: How far (samples) a topic's messages may trail /joint_states in a recording's file order
#: (a lock-step round has one sample in flight; a recorder that reads over DDS a few behind).
TRAIL = 8192


@dataclass
class Run:
    """One recording: its scores over every sample, the samples kept for its figures (every
    ``stride``-th of the N aligned on the /joint_states stamps, and the last), and its
    recorded scenario."""

    t: np.ndarray            # (M,) [s]
    q: np.ndarray            # (M, 3) [rad]
    qd: np.ndarray           # (M, 3) [rad/s]
    x_d: np.ndarray          # (M, 3) [rad]
    u: np.ndarray            # (M, 3) [N m]
    u_a: np.ndarray          # (M, 3) [N m]
    diag: np.ndarray         # (M, k) diagnostics: the message's fields, then the law's extras
    diag_names: list[str]    # their names (cdr.DIAGNOSTICS_FIELDS, then the law's EXTRA)
    scenario: dict           # the recorded scenario document (Resolved.record())
    recording: dict
    resolved: Resolved       # the same, parsed
    #: parameter changes accepted during the run, in order (None: the recording does not say,
    #: e.g. one recovered after its writer was killed; its /parameter_events channel does)
    parameter_changes: list[dict] | None
    scores: dict             # score_arrays' metrics over every sample
    extra: dict              # the law's diagnostics over every sample (score_run's "extra")
    stride: int = 1          # the arrays hold every stride-th sample (and the last)

    @property
    def bound(self) -> Bound:
        """The bound this run is judged against: its scenario's."""
        return self.resolved.bound


class Scorer:
    """The metrics of the module docstring, accumulated over consecutive blocks of aligned
    samples (:meth:`add`, blocks of :data:`BLOCK` samples from the first), :meth:`result`
    at the end."""

    def __init__(self, settling_time_s: float, gamma1: float, max_speed_rad_s: float) -> None:
        self.ts, self.gamma1, self.max_speed = settling_time_s, gamma1, float(max_speed_rad_s)
        self.sq, self.sq_after = np.zeros(3), np.zeros(3)
        self.n_good = self.n_after = self.samples = 0
        self.max_after: float | None = None
        self.first_entry: float | None = None
        self.diverged: float | None = None
        self.max_u = np.full(3, np.nan)
        self.tv = np.zeros(3)
        self.last_u: np.ndarray | None = None

    def add(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, x_d: np.ndarray,
            u: np.ndarray) -> None:
        """The next block of samples: t (n,) [s], q, qd, x_d, u (n, 3)."""
        bad = ~healthy_rows(np.ascontiguousarray(q, dtype=np.float64),
                            np.ascontiguousarray(qd, dtype=np.float64), self.max_speed)
        if self.diverged is None and bad.any():
            self.diverged = float(t[np.argmax(bad)])
        good = ~bad & np.isfinite(x_d).all(1)   # a last sample the controller never answered
        e1 = (q - x_d)[good]                      # (failed run) has no reference: not scored
        tg = t[good]
        norm = np.linalg.norm(e1, axis=1)
        after = tg >= self.ts
        self.sq += np.sum(e1 ** 2, axis=0)
        self.n_good += len(e1)
        if after.any():
            self.sq_after += np.sum(e1[after] ** 2, axis=0)
            self.n_after += int(after.sum())
            peak = float(norm[after].max())
            self.max_after = peak if self.max_after is None else max(self.max_after, peak)
        inside = np.flatnonzero(norm < self.gamma1)
        if self.first_entry is None and len(inside):
            self.first_entry = float(tg[inside[0]])
        uu = u[good]
        if len(uu):                           # fmax: NaN only where no number came
            self.max_u = np.fmax(self.max_u, np.fmax.reduce(np.abs(uu), axis=0))
            steps = np.diff(uu if self.last_u is None else np.vstack([self.last_u, uu]), axis=0)
            self.tv += np.nansum(np.abs(steps), axis=0)
            self.last_u = uu[-1:].copy()
        self.samples += len(t)

    def result(self) -> dict:
        """The metrics of every block added."""
        after = self.n_after > 0
        return {
            "rms_rad": (np.sqrt(self.sq / self.n_good).tolist() if self.n_good
                        else [None] * 3),
            "rms_after_settling_rad": (np.sqrt(self.sq_after / self.n_after).tolist()
                                       if after else [None] * 3),
            "max_error_norm_after_settling_rad": self.max_after,
            # None (n/a): the run ended before Ts without diverging, so the bound was never due
            "ppb_satisfied": (None if not after and self.diverged is None else
                              bool(after and self.max_after < self.gamma1
                                   and self.diverged is None)),
            "first_entry_s": self.first_entry,
            "max_abs_effort_Nm": self.max_u.tolist() if self.n_good else [None] * 3,
            "total_variation_Nm": self.tv.tolist(),
            "diverged_at_s": self.diverged,
            "samples": int(self.samples),
        }


class _Extras:
    """The law's own diagnostics (its EXTRA, the columns of the diagnostics from ``first`` on)
    over consecutive blocks of samples: for each, its ``final`` value and its ``min`` and
    ``max`` (None where it has no finite value)."""

    def __init__(self, names: list[str], first: int) -> None:
        self.names, self.first = names, first
        self.lo = np.full(len(names) - first, np.inf)
        self.hi = np.full(len(names) - first, -np.inf)
        self.final: np.ndarray | None = None

    def add(self, diag: np.ndarray) -> None:
        v = diag[:, self.first:]
        if not len(v):
            return
        ok = np.isfinite(v)
        self.lo = np.minimum(self.lo, np.where(ok, v, np.inf).min(0))
        self.hi = np.maximum(self.hi, np.where(ok, v, -np.inf).max(0))
        self.final = v[-1].copy()

    def result(self) -> dict[str, dict[str, float | None]]:
        def num(x) -> float | None:
            return float(x) if np.isfinite(x) else None
        return {name: {"final": None if self.final is None else num(self.final[i]),
                       "min": num(self.lo[i]), "max": num(self.hi[i])}
                for i, name in enumerate(self.names[self.first:])}


class _Kept:
    """Every ``stride``-th sample of the blocks added (global index) and the last one, the
    stride doubled from 1 whenever more than 2 :data:`FIGURE_POINTS` would be kept: so it is
    the least power of two that keeps at most that many of a run, whatever its blocks."""

    def __init__(self) -> None:
        self.stride, self.seen, self.count = 1, 0, 0
        self.parts: list[tuple[np.ndarray, ...]] = []
        self.last: tuple[np.ndarray, ...] | None = None

    def add(self, *cols: np.ndarray) -> None:
        n = len(cols[0])
        start = (-self.seen) % self.stride
        # copies: a view would keep the whole block alive
        part = tuple(c[start::self.stride].copy() for c in cols)
        self.parts.append(part)
        self.count += len(part[0])
        self.last = tuple(c[-1:].copy() for c in cols) if n else self.last
        self.seen += n
        while self.count > 2 * FIGURE_POINTS:       # every other kept one: index % 2 stride
            whole = [np.concatenate(c) for c in zip(*self.parts)]
            self.parts = [tuple(c[::2] for c in whole)]
            self.stride *= 2
            self.count = len(self.parts[0][0])

    def arrays(self, widths: list[int]) -> list[np.ndarray]:
        """The kept columns, the last sample appended if the stride passed it over."""
        if not self.parts:
            return [np.zeros((0, w)) if w else np.zeros(0) for w in widths]
        cols = [np.concatenate(c) for c in zip(*self.parts)]
        if (self.seen - 1) % self.stride:
            cols = [np.concatenate([c, x]) for c, x in zip(cols, self.last)]
        return cols


class RunScore:
    """A run scored from its aligned samples as they come (:meth:`add`, blocks of any size,
    in order): what :func:`load_run` builds from a recording, and what the in-process backend
    builds of the samples it records, the same to the bit (the sums are taken over blocks of
    :data:`BLOCK` samples from the first, however the samples come)."""

    def __init__(self, resolved: Resolved, diag_names: list[str]) -> None:
        b = resolved.bound
        self.resolved, self.diag_names = resolved, list(diag_names)
        self._scorer = Scorer(b.settling_time_s, b.gamma1, resolved.max_speed_rad_s)
        self._extras = _Extras(self.diag_names, len(DIAGNOSTICS_FIELDS))
        self._kept = _Kept()
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._n = 0

    def add(self, t_ns: np.ndarray, q: np.ndarray, qd: np.ndarray, x_d: np.ndarray,
            u: np.ndarray, u_a: np.ndarray, diag: np.ndarray) -> None:
        """The next samples: stamps t_ns (n,) [ns], q, qd, x_d, u, u_a (n, 3), the
        diagnostics (n, len(diag_names)); NaN where a topic had no message at a stamp."""
        t = t_ns * 1e-9
        self._extras.add(diag)
        self._kept.add(t, q, qd, x_d, u, u_a, diag)
        self._pending.append((t, q, qd, x_d, u))
        self._n += len(t)
        while self._n >= BLOCK:
            self._score(BLOCK)

    def _score(self, k: int) -> None:
        cols = [np.concatenate(c) for c in zip(*self._pending)]
        self._scorer.add(*(c[:k] for c in cols))
        self._pending = [tuple(c[k:] for c in cols)]
        self._n -= k

    @property
    def samples(self) -> int:
        return self._scorer.samples + self._n

    def run(self, meta: dict) -> Run:
        """The :class:`Run`, with the recording's metadata ``meta`` (its records by name)."""
        if self._n:
            self._score(self._n)
        t, q, qd, x_d, u, u_a, diag = self._kept.arrays([0, 3, 3, 3, 3, 3,
                                                         len(self.diag_names)])
        return Run(t=t, q=q, qd=qd, x_d=x_d, u=u, u_a=u_a, diag=diag,
                   diag_names=self.diag_names, scenario=meta["scenario"],
                   recording=meta.get("recording", {}), resolved=self.resolved,
                   parameter_changes=meta.get("parameter_changes", {}).get("changes"),
                   scores=self._scorer.result(), extra=self._extras.result(),
                   stride=self._kept.stride)


def _aligned_blocks(path: str | Path, diag_topic: str):
    """(names of the diagnostics, blocks): consecutive blocks of :data:`BLOCK` samples on the
    /joint_states stamps, each (t_ns, q, qd, x_d, u, u_a, diag) with NaN where a topic has no
    message at a stamp, read one chunk of the file at a time. A topic's message whose sample
    was already scored (more than :data:`TRAIL` samples behind /joint_states in the file) is
    a ValueError: not a recording of the lock-step graph."""
    fields = {rc.TOPIC_REFERENCE: "position", rc.TOPIC_EFFORT_COMMAND: "effort",
              rc.TOPIC_APPLIED_EFFORT: "effort", diag_topic: "values"}
    js_t: list[np.ndarray] = []
    js_q: list[np.ndarray] = []
    js_qd: list[np.ndarray] = []
    pending: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {t: [] for t in fields}
    widths = {rc.TOPIC_REFERENCE: 3, rc.TOPIC_EFFORT_COMMAND: 3, rc.TOPIC_APPLIED_EFFORT: 3}
    names: list[str] = list(DIAGNOSTICS_FIELDS)
    done_ns = None                      # the last stamp scored

    def cut(k: int):
        """The first ``k`` /joint_states rows and the rows of every topic at their stamps;
        the rest stays pending."""
        nonlocal done_ns
        t_all = np.concatenate(js_t)
        q_all, qd_all = np.concatenate(js_q), np.concatenate(js_qd)
        t_ns = t_all[:k]
        js_t[:], js_q[:], js_qd[:] = [t_all[k:]], [q_all[k:]], [qd_all[k:]]
        out = [t_ns, q_all[:k], qd_all[:k]]
        rising = k > 0 and bool(np.all(t_ns[1:] > t_ns[:-1]))
        for topic in fields:
            width = widths.get(topic, len(names))
            parts = pending[topic]
            if not parts:
                out.append(np.full((k, width), np.nan))
                continue
            tt = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
            vv = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
            if done_ns is not None and len(tt) and tt.min() <= done_ns:
                raise ValueError(f"{path}: {topic} has a message stamped {int(tt.min())} ns "
                                 f"more than {TRAIL} samples behind /joint_states in the file: "
                                 "not a recording of the lock-step graph")
            if (rising and len(tt) >= k and vv.shape[1] == width
                    and np.array_equal(tt[:k], t_ns)
                    and (len(tt) == k or tt[k:].min() > t_ns[-1])):
                # the lock-step case: one message at each stamp, in the stamps' order
                col, pending[topic] = vv[:k], [(tt[k:], vv[k:])]
            else:
                col = np.full((k, width), np.nan)
                now = tt <= t_ns[-1] if k else np.zeros(len(tt), dtype=bool)
                if now.any() and vv.size:
                    idx = np.searchsorted(t_ns, tt[now])
                    ok = (idx < k) & (t_ns[np.minimum(idx, k - 1)] == tt[now])
                    if vv.shape[1] == width:
                        col[idx[ok]] = vv[now][ok]
                pending[topic] = [(tt[~now], vv[~now])]
            out.append(col)
        if k:
            done_ns = int(t_ns[-1])
        return out

    def generate():
        diag_seen = False
        for chunk in iter_tapes(path, TOPICS, (diag_topic,)):
            js = chunk[rc.TOPIC_JOINT_STATES]
            if len(js.t_ns):
                js_t.append(js.t_ns)
                js_q.append(js.position)
                js_qd.append(js.velocity)
            for topic, field in fields.items():
                tape = chunk[topic]
                if not len(tape.t_ns):
                    continue
                if topic == diag_topic:
                    if not diag_seen:
                        diag_seen = True
                        names[:] = tape.names
                    elif tape.names != names:   # the law's extras changed: not aligned
                        continue
                pending[topic].append((tape.t_ns, getattr(tape, field)))
            while sum(len(x) for x in js_t) >= BLOCK + TRAIL:
                yield cut(BLOCK)
        while sum(len(x) for x in js_t):
            yield cut(min(BLOCK, sum(len(x) for x in js_t)))
    return names, generate()


def load_run(path: str | Path) -> Run:
    """Read a recording and score it, one chunk at a time (memory does not grow with the
    run): samples aligned on the /joint_states stamps, scored by :class:`RunScore`."""
    meta = read_metadata(path)
    if "scenario" not in meta:
        raise ValueError(f"{path}: no 'scenario' metadata: not a recording of scenarios/run.py")
    try:
        resolved = Resolved.from_record(meta["scenario"], "scenario")
    except ScenarioError as err:
        raise ValueError(f"{path}: its recorded scenario is not readable: {err}") from None
    names, blocks = _aligned_blocks(path, rc.TOPIC_CONTROLLER_DIAGNOSTICS)
    score = None
    for block in blocks:
        score = score or RunScore(resolved, names)     # the names: of the first chunks read
        score.add(*block)
    if score is None or not score.samples:
        raise ValueError(f"{path}: no /joint_states sample was recorded")
    return score.run(meta)


def score_arrays(t: np.ndarray, q: np.ndarray, qd: np.ndarray, x_d: np.ndarray, u: np.ndarray,
                 settling_time_s: float, gamma1: float, max_speed_rad_s: float = 1000.0) -> dict:
    """The metrics of the module docstring from aligned arrays (by the blocks a recording is
    scored in: the same sums)."""
    scorer = Scorer(settling_time_s, gamma1, max_speed_rad_s)
    for lo in range(0, len(t), BLOCK):
        hi = lo + BLOCK
        scorer.add(t[lo:hi], q[lo:hi], qd[lo:hi], x_d[lo:hi], u[lo:hi])
    return scorer.result()


def bound_word(row: dict, kept: str = "kept", lost: str = "lost") -> str:
    """A scored run's bound after Ts in a word: ``kept`` (‖e1‖ < gamma1 from Ts on, not
    diverged), ``lost``, or n/a (the run ended before Ts without diverging: the bound was
    never due, its ``ppb_satisfied`` None)."""
    ppb = row["ppb_satisfied"]
    return "n/a" if ppb is None else kept if ppb else lost


def torque_ratio(row: dict) -> float | None:
    """max_i |u_i| / limit_i of a scored run (its ``max_abs_effort_Nm``) against the PUMA 560
    torque limits (:data:`ppc_controller_node.base.PUMA560_TORQUE_LIMITS_NM`); > 1: the run
    needed more torque than the arm has; None: the run has no samples."""
    u = row["max_abs_effort_Nm"]
    return None if u[0] is None else max(a / b for a, b in zip(u, PUMA560_TORQUE_LIMITS_NM))


def score_run(run: Run, path: str | Path, wall_s: float | None = None) -> dict:
    """Scores of a loaded recording (see the module docstring) plus controller, the bound it
    was judged against, wall time, path."""
    return {"controller": run.resolved.controllers[0], "bound": run.bound.as_dict(),
            "parameter_changes": run.parameter_changes, **run.scores, "extra": run.extra,
            "wall_s": run.recording.get("wall_s") if wall_s is None else wall_s,
            "mcap": str(path), "complete": run.recording.get("complete")}


def score_file(path: str | Path) -> dict:
    """Scores of one recording file."""
    return score_run(load_run(path), path)
