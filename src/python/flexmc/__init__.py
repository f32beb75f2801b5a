"""flexmc from Python: vehicles, margins, simulations and dispersion studies.

Every table is a ``pyarrow.Table`` handed over from Rust through the Arrow C data
interface (no copy); ``.to_pandas()`` and ``polars.from_arrow`` take it directly.

>>> import flexmc
>>> v = flexmc.Vehicle.load("dispersions/vehicles/greensite-maxq.toml")
>>> m = v.margins()
>>> m.margins.to_pandas()[["loop", "gm_low_db", "pm_deg"]]          # doctest: +SKIP
>>> ds = flexmc.Study.load("dispersions/greensite-maxq.toml").run("results/gs", samples=200)
>>> ds.check().to_pandas()                                          # doctest: +SKIP

Errors are raised as :class:`InputError` (a bad file, field or value: the CLI's exit
code 2, with the same message) or :class:`FlexmcError` (its base class).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import pyarrow as pa

from . import _flexmc
from ._flexmc import FlexmcError, InputError

__version__ = _flexmc.__version__
__all__ = [
    "Vehicle",
    "Flight",
    "Study",
    "Dataset",
    "Margins",
    "LinearModel",
    "LoopSystem",
    "Sample",
    "Rerun",
    "Identity",
    "TuneResult",
    "Status",
    "open_dataset",
    "loop_margins",
    "plan",
    "units",
    "to_pandas",
    "to_polars",
    "FlexmcError",
    "InputError",
]

PathLike = Union[str, Path]


def _table(batch) -> pa.Table:
    """A record batch from Rust as a table (no copy)."""
    return pa.Table.from_batches([batch])


def _tables(batches: Sequence, empty_schema=None) -> pa.Table:
    if not batches:
        return pa.table({}) if empty_schema is None else empty_schema.empty_table()
    return pa.Table.from_batches(list(batches))


def units(table: pa.Table) -> Dict[str, str]:
    """The unit of every column that has one (``{"gm_low_db": "dB", "t_s": "s", …}``),
    from the Arrow field metadata flexmc writes (pandas and polars drop it)."""
    out = {}
    for f in table.schema:
        u = (f.metadata or {}).get(b"unit")
        if u:
            out[f.name] = u.decode()
    return out


def to_pandas(table: pa.Table):
    """``table.to_pandas()`` with the units kept: ``df.attrs["units"]`` maps each
    column to its unit, ``df.attrs["metadata"]`` holds the table's metadata (study,
    hash, vehicle file)."""
    df = table.to_pandas()
    df.attrs["units"] = units(table)
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items() if k != b"pandas"}
    df.attrs["metadata"] = meta
    return df


def to_polars(table: pa.Table):
    """``polars.from_arrow(table)``. A polars DataFrame holds no metadata: the units
    are ``flexmc.units(table)`` (a dict by column name), kept beside it."""
    import polars as pl

    return pl.from_arrow(table)


def plan(probability: float, confidence: float, failures: int = 0) -> int:
    """Samples needed to show P(success) >= ``probability`` at ``confidence`` with at
    most ``failures`` failures (``flexmc plan``): ``plan(0.9973, 0.9)`` is 852."""
    if isinstance(failures, bool) or not isinstance(failures, int) or failures < 0:
        raise InputError(f"failures: {failures!r}: a non-negative integer")
    return _flexmc.plan(float(probability), float(confidence), failures)


@dataclass
class Margins:
    """The three tables of ``flexmc margins``: per loop (``margins``), per loop and
    flex/slosh mode (``modes``), and the open-loop responses (``response``)."""

    margins: pa.Table
    modes: pa.Table
    response: pa.Table

    def to_pandas(self):
        """The margins table as a pandas DataFrame (units in ``df.attrs["units"]``)."""
        return to_pandas(self.margins)

    def to_polars(self):
        """The margins table as a polars DataFrame (units: ``self.units``)."""
        return to_polars(self.margins)

    @property
    def units(self) -> Dict[str, str]:
        """The unit of each column of the margins table."""
        return units(self.margins)

    def __repr__(self) -> str:
        return f"Margins({self.margins.num_rows} loops, {self.modes.num_rows} mode rows, {self.response.num_rows} response points)"


@dataclass
class LinearModel:
    """The descriptor model E ẋ = A x + B u, y = C x + D u (``flexmc linearize``)."""

    E: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: List[str]
    inputs: List[str]
    outputs: List[str]
    condition: str

    def to_control(self):
        """A ``control.StateSpace`` (python-control) of the same system: E is folded
        in as E⁻¹A, E⁻¹B (E is the generalized mass matrix, invertible)."""
        import control

        a = np.linalg.solve(self.E, self.A)
        b = np.linalg.solve(self.E, self.B)
        return control.ss(a, b, self.C, self.D, inputs=self.inputs, outputs=self.outputs, states=self.states)

    def frequency_response(self, omega_rad_s: Sequence[float]) -> np.ndarray:
        """C (jωE − A)⁻¹ B + D at each ω, shape (len(ω), outputs, inputs)."""
        out = []
        for w in omega_rad_s:
            out.append(self.C @ np.linalg.solve(1j * w * self.E - self.A, self.B) + self.D)
        return np.array(out)

    def __repr__(self) -> str:
        return f"LinearModel({self.condition}: {len(self.states)} states, {len(self.inputs)} inputs, {len(self.outputs)} outputs)"


@dataclass
class LoopSystem:
    """The broken-loop system L (``flexmc linearize --loops``): all loops open at the
    break point, the delays as Padé blocks, x' = A x + B u, y = C x + D u with one input
    and one output per loop, in ``loops`` order. L = −H·M (the plant and controller with
    the feedback sign folded in), so the loops close through I + L: with python-control,
    ``control.feedback(L.to_control(), np.eye(n))`` is the closed loop, and
    ``control.margin`` of one loop's element with the others closed gives
    ``Vehicle.margins(pade=…)``'s margins. ``freq_hz`` is flexmc's analysis grid."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    loops: List[str]
    break_at: str
    delay_model: str
    condition: str
    freq_hz: np.ndarray

    def to_control(self):
        """A ``control.StateSpace`` with inputs ``<loop>_u`` and outputs ``<loop>_y``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D,
                          inputs=[f"{l}_u" for l in self.loops],
                          outputs=[f"{l}_y" for l in self.loops])

    def frequency_response(self, omega_rad_s: Sequence[float]) -> np.ndarray:
        """L(jω) = C (jωI − A)⁻¹ B + D at each ω, shape (len(ω), loops, loops)."""
        eye = np.eye(self.A.shape[0])
        return np.array([self.C @ np.linalg.solve(1j * w * eye - self.A, self.B) + self.D
                         for w in omega_rad_s])

    def __repr__(self) -> str:
        return (f"LoopSystem({self.condition}: {self.A.shape[0]} states, loops {self.loops}, "
                f"broken at the {self.break_at}, {self.delay_model})")


def _pade_order(pade) -> Optional[int]:
    """None (exact delays), True (the control file's order) or an order ≥ 1."""
    if pade is None or pade is False:
        return None
    if pade is True:
        return 0
    if isinstance(pade, int) and pade >= 1:
        return pade
    raise InputError(f"pade: {pade!r}: give None (exact delays), True (the control file's pade_order) or an order >= 1")


def _values_json(values: Mapping[str, Any]) -> str:
    """``with_values``' mapping as the JSON ``[[path, value], …]`` the binding reads."""
    if not isinstance(values, Mapping):
        raise InputError("with_values: give a mapping {definition path: number or list of numbers}")
    items = []
    for k, x in values.items():
        if hasattr(x, "tolist"):
            x = x.tolist()
        try:
            json.dumps(x, allow_nan=False)
        except (TypeError, ValueError):
            raise InputError(f"with_values.{k}: {x!r} is not a finite number or a list of them") from None
        items.append([str(k), x])
    return json.dumps(items)


class Vehicle:
    """A validated vehicle (``Vehicle.load(path)``; a flight definition needs ``t``)."""

    def __init__(self, inner):
        self._v = inner

    @staticmethod
    def load(path: PathLike, t: Optional[float] = None) -> "Vehicle":
        """Loads a vehicle file, or a flight definition at flight time ``t`` (s)."""
        return Vehicle(_flexmc.Vehicle.load(str(path), t))

    @property
    def name(self) -> str:
        return self._v.name

    @property
    def conditions(self) -> List[str]:
        """Flight condition names."""
        return self._v.conditions

    def show(self, condition: Optional[str] = None, lock_effectors: bool = False) -> str:
        """The ``flexmc show`` report (mass properties, assumption warnings, states,
        open-loop poles) as text."""
        return self._v.show(condition, lock_effectors)

    def linearize(self, condition: Optional[str] = None, lock_effectors: bool = False) -> LinearModel:
        """The analytic linear descriptor model, as numpy arrays with names."""
        j = json.loads(self._v.linearize_json(condition, lock_effectors))
        arr = lambda k: np.array(j[k], dtype=float).reshape(len(j[k]), -1) if j[k] else np.zeros((0, 0))
        return LinearModel(arr("E"), arr("A"), arr("B"), arr("C"), arr("D"), j["states"], j["inputs"], j["outputs"], j.get("condition", ""))

    def frequency_response(self, omega_rad_s: Sequence[float], condition: Optional[str] = None, lock_effectors: bool = False) -> np.ndarray:
        """The plant's frequency response as flexmc computes it, complex, shape
        (len(ω), outputs, inputs)."""
        r = np.array(self._v.frequency_response([float(w) for w in omega_rad_s], condition, lock_effectors))
        return r[..., 0] + 1j * r[..., 1]

    def to_control(self, condition: Optional[str] = None, lock_effectors: bool = False):
        """``self.linearize(...).to_control()``."""
        return self.linearize(condition, lock_effectors).to_control()

    def margins(self, condition: Optional[str] = None, at_actuators: bool = False,
                pade: Union[None, bool, int] = None) -> Margins:
        """Loop-at-a-time margins, flex/slosh mode table, disk margins and closed-loop
        eigenvalues — the tables of ``flexmc margins``. ``pade=True`` (or an order)
        analyses the delays as Padé blocks, as ``flexmc margins --pade`` does: the
        system ``loops()`` returns."""
        m, md, r = self._v.margins(condition, at_actuators, _pade_order(pade))
        return Margins(_table(m), _table(md), _table(r))

    def loops(self, condition: Optional[str] = None, at_actuators: bool = False,
              pade: Union[bool, int] = True) -> LoopSystem:
        """The broken-loop system L, as ``flexmc linearize --loops`` writes it (Padé
        delays of the control file's order, or of order ``pade``)."""
        order = _pade_order(pade)
        if order is None:
            raise InputError("loops: a state space needs the delays as Padé blocks (pade=True or an order)")
        j = json.loads(self._v.loops_json(condition, at_actuators, order))
        n = len(j["loops"])
        arr = lambda k, r, c: np.array(j[k], dtype=float).reshape(r, c)
        nx = len(j["A"])
        return LoopSystem(arr("A", nx, nx), arr("B", nx, n), arr("C", n, nx), arr("D", n, n),
                          j["loops"], j["break_at"], j["delay_model"], j["condition"],
                          np.array(j["freq_hz"], dtype=float))

    def with_values(self, values: Mapping[str, Any]) -> "Vehicle":
        """This vehicle with each definition path set to its value — a number, or a
        list of the same shape as what the path selects — validated as a file would
        be; no file is written. Paths are those of dispersions and tuning
        (``"control.loops[pitch].kp"``, ``"modes[*].freq_hz"``), on the definition as
        loaded (``[beam]`` and ``[modal]`` resolved); a later path wins where two select
        the same number. Bad paths or values raise ``InputError`` naming
        ``with_values.<path>``."""
        return Vehicle(self._v.with_values(_values_json(values)))

    def sweep(self, path: str, values: Sequence[float], condition: Optional[str] = None,
              at_actuators: bool = False) -> Margins:
        """The margins, modes and response tables with ``path`` set to each value in
        turn (``with_values({path: x}).margins()`` for every x, run on every core in
        one call), stacked in the order of ``values``, each table led by a column named
        ``path``."""
        xs = [float(x) for x in values]
        bad = [x for x in xs if not math.isfinite(x)]
        if bad:
            raise InputError(f"sweep of {path}: {bad[0]!r} is not a finite number")
        m, md, r = self._v.sweep(path, xs, condition, at_actuators)
        return Margins(_table(m), _table(md), _table(r))

    def simulate(
        self,
        duration: float,
        inputs: Sequence[str] = (),
        condition: Optional[str] = None,
        dt: Optional[float] = None,
        output_dt: Optional[float] = None,
        open_loop: bool = False,
    ) -> pa.Table:
        """Nonlinear time simulation; ``inputs`` as ``flexmc simulate --input``
        strings (``"wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=1,cycles=3"``).
        One row per output time."""
        return _table(self._v.simulate(duration, list(inputs), condition, dt, output_dt, open_loop))

    def __repr__(self) -> str:
        return f"Vehicle({self.name!r}, conditions={self.conditions})"


class Flight:
    """A flight definition (``Flight.load(path)``): mass states over flight time, the
    modes tracked between them, trajectory and gain schedule."""

    def __init__(self, inner):
        self._f = inner

    @staticmethod
    def load(path: PathLike) -> "Flight":
        return Flight(_flexmc.Flight.load(str(path)))

    @property
    def name(self) -> str:
        return self._f.name

    @property
    def state_times(self) -> List[float]:
        """The flight times of the mass states, s."""
        return self._f.state_times

    def vehicle(self, t: float) -> Vehicle:
        """The vehicle at flight time ``t`` (s), as ``Vehicle.load(path, t=t)``."""
        return Vehicle(self._f.vehicle(float(t)))

    def margins(self, times: Union[str, Sequence[float]], condition: Optional[str] = None,
                at_actuators: bool = False, pade: Union[None, bool, int] = None) -> Margins:
        """The margins, modes and response tables at every flight time of ``times``
        (``"0:1:160"``, ``"0,72,140"`` or a sequence, s), each table led by a ``t_s``
        column: ``flexmc margins FLIGHT --times`` by value, the times run on every
        core in one call."""
        ts = _flexmc.parse_times(times) if isinstance(times, str) else [float(t) for t in times]
        m, md, r = self._f.margins(ts, condition, at_actuators, _pade_order(pade))
        return Margins(_table(m), _table(md), _table(r))

    def loops(self, t: float, condition: Optional[str] = None, at_actuators: bool = False,
              pade: Union[bool, int] = True) -> LoopSystem:
        """The broken-loop system at flight time ``t`` (``Vehicle.loops``)."""
        return self.vehicle(t).loops(condition, at_actuators, pade)

    def __repr__(self) -> str:
        return f"Flight({self.name!r}, mass states at {self.state_times} s)"


ConditionKey = Union[str, Tuple[str, float]]


@dataclass
class Sample:
    """One sample evaluated in memory (``Study.evaluate``). ``margins`` is keyed by
    condition name, or for a flight by ``(flight name, t_s)`` — the ``condition`` and
    ``t_s`` columns of the dataset's tables, whose rows these tables are (a flight's
    tables lead with ``t_s``)."""

    id: int
    status: str
    message: str
    draws: Dict[str, float]
    margins: Dict[ConditionKey, Margins]

    def table(self, which: str = "margins") -> pa.Table:
        """One table (``"margins"``, ``"modes"`` or ``"response"``) of every
        condition stacked, as the dataset holds the sample's rows."""
        if which not in ("margins", "modes", "response"):
            raise InputError(f"table: {which!r}: one of 'margins', 'modes', 'response'")
        ts = [getattr(m, which) for m in self.margins.values()]
        if not ts:
            return pa.table({})
        return pa.concat_tables(ts, promote_options="default")

    def __repr__(self) -> str:
        keys = list(self.margins)
        shown = keys if len(keys) <= 4 else keys[:3] + ["…"]
        return f"Sample({self.id}, {self.status}, {len(self.draws)} draws, {len(keys)} conditions {shown})"


def _progress_callback(progress):
    if callable(progress):
        return progress
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _plain_progress()
    bar = {"t": None}

    def cb(done, total, run):
        if bar["t"] is None:
            bar["t"] = tqdm(total=total, unit="sample")
        bar["t"].n = done
        bar["t"].refresh()
        if done >= total:
            bar["t"].close()

    return cb


def _plain_progress(stream=None, min_interval_s: float = 0.5):
    """Progress without tqdm (``pip install flexmc[progress]`` for a bar): one line on
    stderr, rewritten in place at most every ``min_interval_s`` and at the end."""
    import sys

    state = {"t0": time.monotonic(), "last": -1.0}

    def cb(done, total, run):
        out = stream or sys.stderr
        now = time.monotonic()
        if done < total and now - state["last"] < min_interval_s:
            return
        state["last"] = now
        rate = run / max(now - state["t0"], 1e-9)
        eta = f", {(total - done) / rate:.0f} s left" if 0 < rate and done < total else ""
        end = "\n" if done >= total else ""
        out.write(f"\rflexmc: {done}/{total} samples ({100.0 * done / max(total, 1):.0f} %){eta}   {end}")
        out.flush()

    return cb


class Study:
    """A dispersion study (``Study.load(path)``)."""

    def __init__(self, inner):
        self._s = inner
        #: The summary of the last ``run`` (after Ctrl-C: the interrupted run's).
        self.last_run: Optional[Dict[str, Any]] = None

    @staticmethod
    def load(path: PathLike) -> "Study":
        """Loads a study file and its vehicles, checking every dispersion's target
        (an unknown one is an ``InputError`` here, not at the run)."""
        return Study(_flexmc.Study.load(str(path)))

    def with_values(self, values: Mapping[str, Any]) -> "Study":
        """This study with each definition path set to its value on every vehicle it
        analyses (every condition and flight time): the nominal design the
        dispersions perturb, validated as files would be; no file is written. The
        study's text gains ``[[set]]`` entries, so a run's dataset records the edited
        design (its study hash differs from the file's) and ``check``, ``report``
        and ``rerun`` use it. Paths as in ``Vehicle.with_values``."""
        return Study(self._s.with_values(_values_json(values)))

    @property
    def name(self) -> str:
        return self._s.name

    @property
    def samples(self) -> int:
        """N in the study file (a run may override it: see ``Dataset.identity``)."""
        return self._s.samples

    @property
    def path(self) -> Path:
        return Path(self._s.path)

    def run(
        self,
        out: Optional[PathLike] = None,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        threads: Optional[int] = None,
        resume: bool = False,
        force: bool = False,
        progress: Union[bool, Callable[[int, int, int], None]] = True,
    ) -> "Dataset":
        """Runs the study as ``flexmc run`` does (all cores, GIL released) and returns
        the dataset. ``progress``: a callable ``(done, total, run)``, or True for a
        tqdm bar when tqdm is installed. Ctrl-C stops between chunks and raises
        KeyboardInterrupt; ``run(..., resume=True)`` completes the dataset."""
        for name, x in (("samples", samples), ("seed", seed), ("threads", threads)):
            if x is not None and (isinstance(x, bool) or not isinstance(x, int) or x < 0):
                raise InputError(f"{name}: {x!r}: a non-negative integer")
        out = Path(out) if out is not None else Path(self._s.default_out)
        self.last_run = None
        try:
            self.last_run = self._s.run(str(out), samples, seed, threads, resume, force, _progress_callback(progress))
        except BaseException as e:
            # An interrupted run's summary (interrupted=True, the chunks written).
            self.last_run = getattr(e, "run_summary", None)
            raise
        return Dataset(out)

    def evaluate(self, sample_id: int, samples: Optional[int] = None, seed: Optional[int] = None,
                 dataset: Optional["Dataset"] = None) -> Sample:
        """One sample (0 = nominal) in memory, with its draws and margins tables: the
        sample as a run of ``samples`` samples from ``seed`` has it (default: the
        dataset's N and seed when ``dataset`` is given — it must be of this study —
        else the study file's). A sample's draws depend on N (Latin hypercube strata,
        Sobol' points), so sample 46 of a 200-sample run needs N = 200."""
        if isinstance(sample_id, bool) or not isinstance(sample_id, int) or sample_id < 0:
            raise InputError(f"sample_id: {sample_id!r}: a sample id is an integer >= 0 (0 is the nominal)")
        if dataset is not None:
            ident = dataset.identity
            if ident.study_hash != self._s.study_hash:
                raise InputError(f"dataset {str(dataset.path)!r} is of another study text than {str(self._s.path)!r} (its study hash differs)")
            for name, given, theirs in (("samples", samples, ident.samples), ("seed", seed, ident.seed)):
                if given is not None and given != theirs:
                    raise InputError(f"{name}={given} contradicts the dataset's {name} = {theirs}")
            samples, seed = ident.samples, ident.seed
        for name, x in (("samples", samples), ("seed", seed)):
            if x is not None and (isinstance(x, bool) or not isinstance(x, int) or x < 0):
                raise InputError(f"{name}: {x!r}: a non-negative integer")
        status, message, draws, conds = self._s.evaluate(sample_id, samples, seed)
        ms = {}
        for cond, t_s, m, md, r in conds:
            key: ConditionKey = cond if t_s is None else (cond, t_s)
            ms[key] = Margins(_table(m), _table(md), _table(r))
        return Sample(sample_id, status, message, dict(draws), ms)

    def tune(self, tuning: PathLike, threads: Optional[int] = None) -> "TuneResult":
        """Runs the tuning file ``tuning`` (it must name this study), as ``flexmc tune
        --no-verify`` does: the tuned study and vehicle files are written beside the
        originals. Verify on a fresh seed with ``Study.load(result.study).run(seed=...)``
        and ``Dataset.check()``."""
        (study, paths, initial, tuned, feasible, cons, hist, out_study, files) = _flexmc.tune(str(tuning), threads)
        if Path(study).resolve() != Path(self._s.path).resolve():
            raise InputError(f"{tuning}: tunes {study}, not this study ({self._s.path})")
        return TuneResult(
            parameters=list(paths),
            initial=list(initial),
            tuned=list(tuned),
            feasible=feasible,
            constraints=_table(cons),
            history=_table(hist),
            study=Path(out_study),
            files=[Path(f) for f in files],
        )

    def rare_event(self, requirement: Optional[str] = None, per_level: int = 1000, p0: float = 0.1,
                   max_levels: int = 12, seed: int = 1, threads: Optional[int] = None) -> "RareEvent":
        """The probability that one requirement fails, by subset simulation
        (``flexmc rare-event``): the estimate, its CoV and 90 % interval, each level's
        threshold and acceptance, and every level's points (a ``level`` column, the
        slack, each parameter's sigma coordinate and draw)."""
        (name, p, cov, lo, hi, reached, evals, levels, points) = _flexmc.rare_event(
            str(self._s.path), requirement, per_level, p0, max_levels, seed, threads)
        return RareEvent(name, p, cov, (lo, hi), reached, evals, _table(levels), _table(points))

    def __repr__(self) -> str:
        return f"Study({self.name!r}, samples={self.samples})"


@dataclass
class RareEvent:
    """What ``Study.rare_event`` found: P(fail) with its coefficient of variation and
    interval; ``reached`` is False when no point failed within the levels (then
    ``probability`` is an upper bound)."""

    requirement: str
    probability: float
    cov: float
    interval: Tuple[float, float]
    reached: bool
    evaluations: int
    levels: pa.Table
    points: pa.Table

    def __repr__(self) -> str:
        bound = "" if self.reached else "below "
        return f"RareEvent({self.requirement!r}: P = {bound}{self.probability:.3e}, CoV {self.cov:.2f}, {self.evaluations} evaluations)"


@dataclass
class TuneResult:
    """What ``Study.tune`` found: parameter paths with their initial and tuned values,
    whether every requirement and goal holds on the design set, one row per constraint
    (requirement or goal on a plant) with its slack before and after, the iteration
    history (one row per evaluation), and the tuned files."""

    parameters: List[str]
    initial: List[float]
    tuned: List[float]
    feasible: bool
    constraints: pa.Table
    history: pa.Table
    study: Path
    files: List[Path]

    def __repr__(self) -> str:
        return f"TuneResult({len(self.parameters)} parameters, feasible={self.feasible}, {self.history.num_rows} evaluations -> {self.study})"


@dataclass
class Rerun:
    """One re-run sample at one condition (``Dataset.rerun``); ``error`` says why a
    rejected or failed sample has no results."""

    id: int
    condition: str
    t_s: Optional[float]
    error: Optional[str]
    margins: Optional[Margins]
    history: Optional[pa.Table]

    def __repr__(self) -> str:
        at = self.condition if self.t_s is None else f"{self.condition}, t_s={self.t_s:g}"
        if self.error is not None:
            what = f"error: {self.error[:80]}"
        else:
            parts = []
            if self.margins is not None:
                parts.append(f"{self.margins.margins.num_rows} margin rows")
            if self.history is not None:
                parts.append(f"history {self.history.num_rows}×{self.history.num_columns}")
            what = ", ".join(parts) or "no results"
        return f"Rerun({self.id}, {at}: {what})"


@dataclass(frozen=True)
class Identity:
    """Which run a dataset holds: its study (name, the hash of its text, the file it
    was run from), N, seed and the flexmc that wrote it, and how many samples (nominal
    included) its complete chunks hold of the run's."""

    study: str
    study_hash: str
    samples: int
    seed: int
    flexmc_version: str
    study_file: str
    complete_samples: int
    total_samples: int


@dataclass(frozen=True)
class Status:
    """What ``Dataset.status()`` found: whether every sample is done, the samples
    done and in the run (nominal included), their ok/rejected/failed counts, the
    chunks complete, missing (not yet run) and bad (``(first, last, reason)``, to be
    recomputed by ``run(resume=True)``), part files per table, whether a run holds
    the dataset now (``live``) and its writers ``(host, pid, chunks)``."""

    complete: bool
    samples_done: int
    samples_total: int
    ok: int
    rejected: int
    failed: int
    chunks_complete: int
    chunks_missing: int
    chunks_total: int
    bad_chunks: List[Tuple[int, int, str]]
    part_files: Dict[str, int]
    live: bool
    writers: List[Tuple[str, int, List[Tuple[int, int]]]]

    def __repr__(self) -> str:
        bad = f", {len(self.bad_chunks)} bad chunks" if self.bad_chunks else ""
        live = ", a run is writing" if self.live else ""
        return (f"Status({self.samples_done}/{self.samples_total} samples: {self.ok} ok, "
                f"{self.rejected} rejected, {self.failed} failed; chunks {self.chunks_complete}/{self.chunks_total}{bad}{live})")


class Dataset:
    """A dataset directory written by ``flexmc run`` or ``Study.run``; opening one
    reads and checks its manifest (``InputError`` for a directory that is no dataset,
    or an incomplete one unless ``allow_incomplete``)."""

    def __init__(self, path: PathLike, allow_incomplete: bool = False):
        self.path = Path(path)
        self.allow_incomplete = allow_incomplete
        self._identity = Identity(*_flexmc.dataset_identity(str(self.path), allow_incomplete))

    @property
    def identity(self) -> Identity:
        return self._identity

    def status(self, verify: bool = False) -> "Status":
        """``flexmc status``: chunks complete, missing and bad, samples by status,
        part files per table, and the writers at work (``verify`` hashes every part,
        not only the samples table's). An incomplete dataset is reported, not refused."""
        return Status(**_flexmc.dataset_status(str(self.path), verify))

    def report(self, out: Optional[PathLike] = None, study: Optional[PathLike] = None,
               max_curves: int = 200, worst_cases: Sequence[PathLike] = ()) -> Path:
        """``flexmc report``: the HTML page (default ``<dataset>/report.html``),
        written whole or not at all; ``worst_cases`` are ``flexmc worst-case --json``
        records of the same study. Returns the page's path."""
        out = Path(out) if out is not None else self.path / "report.html"
        _flexmc.report(str(self.path), str(out), None if study is None else str(study),
                       int(max_curves), self.allow_incomplete, [str(w) for w in worst_cases])
        return out

    def table(self, name: str) -> pa.Table:
        """One table of the dataset (``samples``, ``margins``, ``modes``,
        ``histories``, …) from its part files in order."""
        return _tables(_flexmc.read_table(str(self.path), name, self.allow_incomplete))

    def margins(self) -> pa.Table:
        return self.table("margins")

    def samples(self) -> pa.Table:
        return self.table("samples")

    def modes(self) -> pa.Table:
        return self.table("modes")

    def envelopes(self) -> pa.Table:
        """The time-history envelopes a simulation study writes when it completes
        (per output time: min, max, order statistics)."""
        return self.table("envelopes")

    def margins_envelopes(self) -> pa.Table:
        """A flight study's margins envelopes against flight time."""
        return self.table("margins_envelopes")

    def time_histories(self) -> pa.Table:
        """The kept time-history channels of every sample."""
        return self.table("time_histories")

    def rerun(self, ids: Sequence[int], study: Optional[PathLike] = None) -> List["Rerun"]:
        """Re-runs samples with exactly their draws (``flexmc rerun``): per sample and
        condition the margins tables and the full time history (every channel)."""
        rows = _flexmc.rerun(str(self.path), [int(i) for i in ids], None if study is None else str(study), self.allow_incomplete)
        out = []
        for sid, cond, t_s, msg, m, th in rows:
            out.append(Rerun(sid, cond, t_s, msg, None if m is None else Margins(*(_table(x) for x in m)), None if th is None else _table(th)))
        return out

    def check(self, study: Optional[PathLike] = None) -> pa.Table:
        """The verdicts of the study's requirements (``flexmc check``) as a table."""
        return _table(_flexmc.check(str(self.path), None if study is None else str(study), self.allow_incomplete))

    def summary(self, metrics: Optional[Sequence[str]] = None, top: int = 5) -> str:
        """The ``flexmc summary`` report as text."""
        return _flexmc.summary(str(self.path), None if metrics is None else list(metrics), top, self.allow_incomplete)

    def sensitivity(self, metrics: Optional[Sequence[str]] = None) -> pa.Table:
        """What drives each metric (``flexmc summary``'s sensitivity), one row per
        condition, loop, metric and parameter: ``method`` is ``given_data``
        (first-order share of the variance, ``first`` with its 90 % bootstrap interval
        ``first_lo``/``first_hi``, and Spearman's ``rho``) or ``saltelli`` (a Saltelli
        study: ``first`` and ``total`` Sobol' indices with their intervals)."""
        return _table(_flexmc.sensitivity(str(self.path), None if metrics is None else list(metrics), self.allow_incomplete))

    def sensitivity_over_time(self, loop: str, metric: str, condition: Optional[str] = None) -> pa.Table:
        """The sensitivity of one loop's metric at every flight time of a flight
        dataset (the columns of ``sensitivity()``, ``t_s`` set), each time with its
        bootstrap intervals."""
        return _table(_flexmc.sensitivity_over_time(str(self.path), loop, metric, condition, self.allow_incomplete))

    def failure_drivers(self, study: Optional[PathLike] = None) -> pa.Table:
        """Each requirement's failure drivers: per parameter the two-sample
        Kolmogorov-Smirnov ``distance`` between its failed and passed samples, its
        ``p_value``, the Bonferroni ``threshold`` at 5 % and whether it is
        ``significant``, with the group sizes and medians."""
        return _table(_flexmc.failure_drivers(str(self.path), None if study is None else str(study), self.allow_incomplete))

    def __repr__(self) -> str:
        i = self._identity
        return f"Dataset({str(self.path)!r}: study {i.study!r}, N = {i.samples}, seed {i.seed})"


def open_dataset(path: PathLike, allow_incomplete: bool = False) -> Dataset:
    """Opens a dataset directory."""
    return Dataset(path, allow_incomplete)


def loop_margins(system, names: Optional[Sequence[str]] = None, delay_s: Optional[Sequence[float]] = None, positive: bool = False, sigmas: Sequence[float] = (-1.0, 0.0, 1.0)) -> Dict[str, pa.Table]:
    """Margins of a loop from elsewhere (``flexmc loop-margins``): ``system`` is a
    python-control ``StateSpace`` or ``TransferFunction`` (converted with
    ``control.ss``), or an ``(A, B, C, D)`` tuple. Returns the margins, crossings,
    disks and response tables."""
    if isinstance(system, tuple):
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in system)
    else:
        import control

        s = control.ss(system)
        if getattr(s, "dt", 0) not in (0, None):
            raise InputError(f"sample time {s.dt}: discrete-time loops are not analysed (continuous time only)")
        a, b, c, d = (np.asarray(x, dtype=float) for x in (s.A, s.B, s.C, s.D))
    m = b.shape[1]
    names = list(names) if names is not None else (["L"] if m == 1 else [f"L{i + 1}" for i in range(m)])
    delay_s = list(delay_s) if delay_s is not None else [0.0] * m
    t = _flexmc.loop_margins(a.tolist(), b.tolist(), c.tolist(), d.tolist(), names, delay_s, positive, list(sigmas))
    return dict(zip(["margins", "crossings", "disks", "response"], (_table(x) for x in t)))
