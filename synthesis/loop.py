"""The exchange loop: Ipopt proposes, the verifier judges.

Each iteration solves the NLP of ``synthesis.model`` on the current samples (a warm start from the
previous design; on failure, random starts) and hands the proposal to :func:`solver.verify` with
the tolerance box of the spec:

- ``true``: the design is certified; the loop ends.
- ``false``: the witness pose joins the samples with its failing wrench vertices.
- ``unknown``: the centres of undecided boxes are point-tested and those where the tension margin
  is below MARGIN_TEST times the NLP's join the samples (with the probe grid's);
  if none fails, the same design is verified again from its undecided boxes at a finer resolution
  (at most ``refine_steps`` halvings, down to the finest resolution), and then the margin delta
  is raised. Refining stops early when a geometry within tolerance fails at an undecided box, or
  when the undecided volume does not shrink.

Each proposal is verified coarse first (a proof at any resolution is a proof).

After every proposal a coarse grid is point-tested too, and its failing poses join the samples
(spread out, a few per iteration). If the NLP has no solution, delta is lowered; at the smallest
delta the requirements are infeasible at the samples and the loop ends. Budgets: iterations and
time; ``cancel`` (a callable or an Event) stops it between steps and inside the verifier.

After every start's first certificate, the sampled relaxation is solved from random starts too
(its lowest design becomes a start), and the gap is closed from each start's relaxed design,
lowest relaxation first (docs/synthesis.md, "The loop").
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import solver
from solver.identity import software_version
from solver.results import VerifyResult
from synthesis import samples as S
from synthesis.layout import Layout
from synthesis.model import Nlp, Solution
from synthesis.results import (
    Iteration,
    NlpAttempt,
    StartOutcome,
    SynthesisProgress,
    SynthesisResult,
    Timing,
    Verification,
    VerifierCall,
    spec_fingerprint,
)
from synthesis.spec import Spec, load_spec

ProgressCallback = Callable[[SynthesisProgress], Any]

#: First-iteration tensions come from solver.tension_distribution when there are at most this
#: many (pose, vertex) pairs (each QP costs a few ms); otherwise they start at mid-range.
INITIAL_QP_PAIRS = 128

#: Undecided boxes point-tested per verifier answer, at most.
UNDECIDED_TESTS = 200

#: Undecided boxes point-tested with perturbed geometries (tolerance > 0), at most.
TOLERANCE_TESTS = 50

#: A refinement that leaves more than this fraction of the undecided volume stops refining.
STUCK_RATIO = 0.6

#: Box budget of the verifier's search for failing points of a relaxed design (it needs a
#: witness, not a proof).
RELAXATION_BOXES = 20_000

#: Points per axis of the grid point-tested on a relaxed design when the verifier finds none.
RELAXATION_PROBE = 9

#: Two starts whose first certified designs differ by less than this fraction of every
#: variable's range found the same local optimum: the later one is not taken further.
SAME_DESIGN = 1e-3

#: Two starts whose first NLP solutions differ by less than this fraction of every variable's
#: range lead to the same local optimum: only the first is pursued.
SAME_START = 1e-2

#: A pose joins the samples when the proposal's tension margin there is below this fraction of
#: the NLP's margin (not only where it fails outright): the exchange then converges to the
#: semi-infinite problem at that margin, with several samples per proposal, instead of one
#: witness at a time (planar-6).
MARGIN_TEST = 0.5

#: Smallest positive margin when raising it from 0.
DELTA_STEP = 0.01

#: The clearance margin's first step and its largest value, as fractions of the smallest
#: clearance requirement (it grows by ``delta_growth`` in between). Its own margin: the verifier's
#: separating planes lose a length over a box of poses, which the tension margin does not measure
#: (spatial-8 at +-0.1 rad: 3 mm of 10 over boxes of 0.0125, less over the clearance pass's finer
#: ones, solver.clearance.CLEARANCE_REFINE).
CLEARANCE_STEP = 0.25
MAX_CLEARANCE = 1.0

NO_DESIGN = "no certified design within budget"


class _Run:
    """The state of one synthesis; ``run()`` is the loop."""

    def __init__(self, spec: Spec, progress: ProgressCallback | None, cancel: Any):
        self.spec, self.opt = spec, spec.options
        self.layout = Layout.of(spec)
        self.rng = np.random.default_rng(self.opt.seed)
        req = spec.requirements
        self.vertices = S.wrench_vertices(req.wrenches.min, req.wrenches.max)
        self.ws_lo, self.ws_hi = np.array(req.workspace.min, dtype=float), np.array(req.workspace.max, dtype=float)
        widths = self.ws_hi - self.ws_lo
        # The resolutions that matter when refining (_finer): positions, and angles when some angle
        # of the workspace is free.
        self.used = [True, any(widths[k] > 0 for k in spec.robot.info.orientation_indices)]
        self.scale = np.where(widths > 0, widths, 1.0)
        self.samples = S.initial(self.ws_lo, self.ws_hi, len(self.vertices), spec.robot.info.orientation_indices)
        if req.clearance is not None:  # every check at the first few poses: see synthesis.samples
            every = S.every_check(spec.m, req.clearance.cables is not None, req.clearance.platform is not None)
            for s in self.samples:
                s.checks = list(every)
        self.delta = float(self.opt.delta)
        # Metres added to every clearance the NLP asks for (synthesis.model), raised when the
        # clearance pass is what is left undecided; kept from start to start, like the samples.
        self.clearance_margin = 0.0
        self.eps = [float(self.opt.eps_position), float(self.opt.eps_orientation)]
        self.x = self.layout.start if self.opt.start == "spec" else self.layout.random(self.rng)
        self.progress_cb, self.cancel = progress, _cancel_check(cancel)
        self.history: list[Iteration] = []
        self.timing = Timing()
        self.started = time.monotonic()
        self.calls = 0
        self.best: tuple[np.ndarray, Solution | None, VerifyResult | None] = (self.x, None, None)
        self.iteration = 0
        # Multi-start: the best certified design of the current start and of the whole run
        # (objective, design, solution, verification), each start's outcome and certified design.
        self.start_label = self.opt.start
        self.start_best: tuple[float, np.ndarray, Solution, VerifyResult] | None = None
        self.certified_best: tuple[float, np.ndarray, Solution, VerifyResult] | None = None
        self.starts: list[StartOutcome] = []
        self.start_designs: list[tuple[str, np.ndarray]] = []  # each start's best certified design
        self.certified_designs: list[tuple[str, np.ndarray]] = []  # every certified design, by start
        self.relaxed: dict[tuple[str, int], float | None] = {}  # relaxation by start and samples
        self.relaxed_solution: dict[str, Solution] = {}  # each start's latest relaxed design
        self.relaxation: float | None = None
        self.cut_short: str | None = None  # why a budget stopped a solver inside a step
        self.fresh = True  # the next proposal is a start's first
        self.stopped_by: str | None = None  # the budget or the user that ended the search early

    # --- helpers -----------------------------------------------------------------------------
    def remaining(self) -> float:
        return self.opt.time_limit - (time.monotonic() - self.started)

    def report(
        self,
        phase: str,
        objective: float | None = None,
        verdict: str | None = None,
        verifier: Any = None,
        samples: int | None = None,
        stats: Any = None,
    ) -> None:
        if self.progress_cb is None:
            return
        self.progress_cb(
            SynthesisProgress(
                phase=phase,
                iteration=self.iteration,
                delta=self.delta,
                samples=len(self.samples) if samples is None else samples,
                eps_position=self.eps[0],
                eps_orientation=self.eps[1],
                objective=objective,
                verdict=verdict,
                verifier=verifier,
                stats=stats,
                elapsed=time.monotonic() - self.started,
            )
        )

    def seed_tensions(self) -> None:
        """First-iteration tensions: the centred distribution where cheap and feasible."""
        if sum(len(s.vertices) for s in self.samples) > INITIAL_QP_PAIRS:
            return
        try:
            problem = self.layout.problem(self.x)
            lo, hi = np.array(problem.tau_min), np.array(problem.tau_max)
            for s in self.samples:
                t = np.full((len(s.vertices), self.spec.m), 0.5)
                for j, v in enumerate(s.vertices):
                    r = solver.tension_distribution(problem, s.pose.tolist(), self.vertices[v].tolist(), "centred")
                    if r.feasible:
                        t[j] = (np.array(r.tensions) - lo) / (hi - lo)
                s.tensions = t
        except solver.WfwError:
            return  # e.g. a cable of zero length at the start: Ipopt will say so

    # --- the NLP -----------------------------------------------------------------------------
    def propose(self, record: Iteration) -> Solution | None:
        t0 = time.perf_counter()
        nlp = Nlp(self.layout, self.samples, self.vertices, self.delta, self.clearance_margin)
        self.timing.build_seconds += time.perf_counter() - t0
        record.pairs = nlp.size_t // self.spec.m
        # A start's first proposal takes mid-range tensions: those stored belong to another design.
        fresh, self.fresh = self.fresh, False
        starts = [(self.start_label if fresh else "warm", self.x, fresh)]
        starts += [(f"random-{k}", self.layout.random(self.rng), True) for k in range(1, self.opt.attempts)]
        for label, x0, fresh in starts:
            if self.remaining() <= 0 or self.cut_short is not None or self.cancel():
                break
            z0 = nlp.initial(x0, fresh=fresh)
            sol = nlp.solve(z0, self.opt.ipopt, wall_time=self.remaining())
            self.timing.build_seconds += nlp.build_seconds
            self.timing.ipopt_seconds += sol.seconds
            self.timing.nlp_solves += 1
            self.check_wall_time(sol)
            ok = sol.success and self.spaced(sol.x, record)
            record.attempts.append(
                NlpAttempt(
                    start=label,
                    status=sol.status,
                    success=ok,
                    iterations=sol.iterations,
                    seconds=sol.seconds,
                    objective=sol.objective if ok else None,
                )
            )
            if ok:
                return sol
        return None

    def spaced(self, x: np.ndarray, record: Iteration) -> bool:
        """Does design x meet ``anchor_spacing`` exactly (nominal anchors, in floats)? The NLP
        asks for a little more; a solution short of it is not proposed."""
        s = self.spec.requirements.anchor_spacing
        if s is None:
            return True
        a = np.array(self.layout.points(x)[0], dtype=float)
        close = [(i, j) for i, j in self.layout.spaced_pairs() if np.linalg.norm(a[i] - a[j]) < s]
        if close:
            record.action = f"anchors {close[0][0]} and {close[0][1]} closer than anchor_spacing {s:g} m"
        return not close

    def close_checks(self, x: np.ndarray) -> None:
        """Every sample gains the clearance checks that come close in design x (the next NLP
        keeps them clear there, and only those: a few per sample, not every pair)."""
        if self.spec.requirements.clearance is None:
            return
        try:
            S.add_close_checks(self.layout.problem(x), self.samples)
        except solver.WfwError:
            return  # e.g. a cable of zero length: the NLP and the verifier will say so

    # --- the verifier ------------------------------------------------------------------------
    def verify(self, problem: solver.Problem, record: Iteration, resume: VerifyResult | None = None) -> VerifyResult:
        budget = self.remaining()
        limit = budget if self.opt.verify_time_limit is None else min(budget, self.opt.verify_time_limit)
        t0 = time.perf_counter()
        result = solver.verify(
            problem,
            eps_position=self.eps[0],
            eps_orientation=self.eps[1],
            max_boxes=self.opt.verify_max_boxes,
            time_limit=max(limit, 0.1),
            threads=self.opt.threads,
            resume=resume,
            progress=lambda p: self.report("verify", record.objective, verifier=p),
            cancel=self.cancel,
        )
        self.timing.verify_seconds += time.perf_counter() - t0
        self.calls += 1
        if result.stats.status == "time_limit":
            self.cut_short = "time limit reached inside the verifier"
        record.verifier.append(
            VerifierCall(
                eps_position=self.eps[0],
                eps_orientation=self.eps[1],
                resumed=resume is not None,
                verdict=result.verdict,
                stats=result.stats,
            )
        )
        return result

    def new_samples(
        self,
        problem: solver.Problem,
        result: VerifyResult,
        probed: list[S.Sample] | None = None,
        level: float | None = None,
    ) -> list[S.Sample]:
        """Poses where the design's tension margin is below ``level`` (default MARGIN_TEST times
        the NLP's margin): the witness first, then undecided centres and the probe grid
        (``probed``: its poses for this design, when already tested: the grid does not change as
        the resolution is refined, and in 6-D it is thousands of point tests). Poses that fail
        outright come before those that only break the margin (the worst first, spread out)."""
        level = MARGIN_TEST * self.delta if level is None else level
        test = S.tightened(problem, level)
        first: list[S.Sample] = []
        if result.verdict == "false" and result.witness is not None:
            w = result.witness
            pose = np.array(w.pose)
            found = S.failing(test, [pose], self.vertices, "witness")
            index = int(np.flatnonzero(np.all(self.vertices == np.array(w.wrench), axis=1))[0])
            vertices = sorted(set(found[0].vertices if found else []) | {index})
            first.append(S.Sample(pose, vertices, "witness"))
        if result.clearance is not None and result.clearance.witness is not None:
            # Two cables (or a cable and the body) too close: the pose joins with that check.
            w = result.clearance.witness
            check = (w.cable, S.PLATFORM if w.other is None else w.other)
            first.append(S.Sample(np.array(w.pose), [], "clearance", checks=[check]))
        points = S.undecided_points(result.undecided, UNDECIDED_TESTS)
        others = S.failing(test, points, self.vertices, "undecided")
        others += S.clearance_failing(problem, points, "undecided", MARGIN_TEST * self.clearance_margin)
        if self.opt.probe:
            others += probed if probed is not None else self.probe(test)
        room = max(self.opt.max_new_samples - len(first), 0)
        if test is problem:
            return first + S.spread(others, self.samples + first, self.scale, room)
        failed = solver.failing_wrenches(problem, [s.pose.tolist() for s in others])
        worst = {id(s) for s, bad in zip(others, failed) if bad}
        chosen = S.spread([s for s in others if id(s) in worst], self.samples + first, self.scale, room)
        rest = [s for s in others if id(s) not in worst]
        return first + chosen + S.spread(rest, self.samples + first + chosen, self.scale, room - len(chosen))

    def probe(self, problem: solver.Problem) -> list[S.Sample]:
        return S.failing(problem, S.grid(self.ws_lo, self.ws_hi, self.opt.probe), self.vertices, "probe")

    def keep(self, sol: Solution, result: VerifyResult) -> None:
        """The best candidate: the latest proposal not disproven (verdict true or unknown), else the latest."""
        previous = self.best[2]
        if result.verdict != "false" or previous is None or previous.verdict == "false":
            self.best = (sol.x, sol, result)

    def finest(self) -> list[float]:
        return [float(self.opt.min_eps_position), float(self.opt.min_eps_orientation)]

    def refine(self) -> bool:
        new = _finer(self.eps, self.finest(), self.used)
        if new == self.eps:
            return False
        self.eps = new
        return True

    def judge(self, problem: solver.Problem, sol: Solution, record: Iteration) -> VerifyResult:
        """Verify a proposal (coarse first); on unknown without failing points, refine; add the
        failing points found as samples. The verifier's last answer."""
        self.eps = [float(self.opt.eps_position), float(self.opt.eps_orientation)]
        result, steps, stuck = self.verify(problem, record), 0, False
        probed: list[S.Sample] | None = None
        while True:
            self.keep(sol, result)
            if result.verdict == "true" or self.cancel() or self.remaining() <= 0 or self.cut_short is not None:
                return result
            if probed is None and self.opt.probe:
                probed = self.probe(S.tightened(problem, MARGIN_TEST * self.delta))
            candidates = self.new_samples(problem, result, probed)
            added = [s.pose.tolist() for s in candidates if S.merge(self.samples, s, self.scale)]
            if added:
                record.added, record.action = added, f"{len(added)} sample poses added"
                return result
            if result.verdict != "unknown":
                return result  # a witness already among the samples: only more margin helps
            if not stuck:
                points = S.undecided_points(result.undecided, TOLERANCE_TESTS)
                stuck = S.fails_within_tolerance(problem, points, self.rng)
                if stuck:
                    record.action = "a geometry within tolerance fails at an undecided box"
            # Refine up to refine_steps times (a count, never a time: the answer must not depend
            # on the machine's speed).
            if stuck or steps >= self.opt.refine_steps or self.cut_short is not None or not self.refine():
                return result
            steps += 1
            record.action = f"resolution refined to {self.eps[0]:g} m, {self.eps[1]:g} rad"
            before = _volume(result)
            result = self.verify(problem, record, resume=result)
            # A thin layer of undecided boxes shrinks as they are halved; one that does not is a
            # region where some geometries within tolerance fail: more margin helps, not more boxes.
            stuck = result.verdict == "unknown" and _volume(result) > STUCK_RATIO * before

    # --- the loop ----------------------------------------------------------------------------
    def stop_reason(self, last_iteration: int) -> tuple[str, str] | None:
        """A budget or a cancel that ends the run (or this start): (status, reason), else None."""
        if self.cancel():
            self.stopped_by = "cancelled"
            return "cancelled", "cancelled"
        if self.cut_short is not None:
            self.stopped_by = "time_limit"
            return "time_limit", self.cut_short
        if self.remaining() <= 0:
            self.stopped_by = "time_limit"
            return "time_limit", f"time limit of {self.opt.time_limit:g} s reached"
        if self.iteration >= last_iteration:
            return "iteration_limit", f"{self.opt.max_iterations} iterations used"
        return None

    def step(self, phase: str) -> tuple[Iteration, Solution | None, VerifyResult | None]:
        """One exchange iteration at the current margin: propose, then judge."""
        self.iteration += 1
        t_it = time.perf_counter()
        record = Iteration(
            iteration=self.iteration,
            start=self.start_label,
            phase=phase,
            delta=self.delta,
            samples=len(self.samples),
            pairs=0,
        )
        self.history.append(record)
        self.report("nlp")
        sol = self.propose(record)
        if sol is None:
            record.seconds = time.perf_counter() - t_it
            return record, None, None
        for s, t in zip(self.samples, sol.tensions):
            s.tensions = t
        record.design, record.objective, record.terms = self.layout.named(sol.x), sol.objective, sol.terms
        record.max_tension, record.delta = sol.max_tension, sol.delta
        self.report("proposal", sol.objective)
        if phase == "close" and sol.objective >= self.start_best[0]:
            # Certified or not, it would not improve on the start's best design: no verification
            # (in 6-D a proof near the margin takes millions of boxes); the margin counts as failed.
            record.action = f"objective {sol.objective:g} not below the certified {self.start_best[0]:g}: not verified"
            record.seconds = time.perf_counter() - t_it
            return record, sol, None
        self.close_checks(sol.x)
        result = self.judge(self.layout.problem(sol.x), sol, record)
        record.verdict = result.verdict
        self.report("verdict", sol.objective, verdict=result.verdict, samples=record.samples, stats=result.stats)
        if result.verdict == "true":
            record.action = "certified"
            self.found(sol, result)
        record.seconds = time.perf_counter() - t_it
        return record, sol, result

    def found(self, sol: Solution, result: VerifyResult) -> None:
        """A certified design: the start's best and the run's best if its objective is lower."""
        entry = (sol.objective, sol.x.copy(), sol, result)
        self.certified_designs.append((self.start_label, entry[1]))
        if self.start_best is None or sol.objective < self.start_best[0]:
            self.start_best = entry
        if self.certified_best is None or sol.objective < self.certified_best[0]:
            self.certified_best = entry

    def first_certificate(self, last_iteration: int) -> tuple[str, str]:
        """Exchange iterations from the start design until a proposal is certified: a witness or
        failing point becomes a sample; with nothing to add the margin is raised; without an NLP
        solution it is lowered."""
        while True:
            stop = self.stop_reason(last_iteration)
            if stop is not None:
                return stop
            record, sol, result = self.step("certify")
            if sol is None:
                if self.delta > self.opt.min_delta:
                    self.delta = max(
                        self.opt.min_delta, self.delta / self.opt.delta_growth if self.delta > DELTA_STEP else 0.0
                    )
                    record.action = f"no NLP solution: margin lowered to {self.delta:g}"
                    continue
                if self.clearance_margin > 0:  # it may be what leaves no solution: dropped before giving up
                    self.clearance_margin = 0.0
                    record.action = "no NLP solution: clearance margin dropped"
                    continue
                record.action = "no NLP solution at the smallest margin: stop"
                return "infeasible", (
                    "Ipopt found no solution at the samples even with the smallest margin: the requirements "
                    "look impossible (a local infeasibility of Ipopt, not a proof that no design exists)"
                )
            self.x = sol.x
            if result.verdict == "true":
                return "certified", ""
            if record.added or self.stop_reason(last_iteration) is not None:
                continue
            raised = self.raise_margins(result, max(self.delta, sol.delta))
            if not raised:
                record.action = "nothing to add and the margins at their largest: stop"
                return "stalled", (
                    f"the margin reached max_delta = {self.opt.max_delta:g} (or the clearance margin its largest) "
                    "and the verifier still cannot decide"
                )
            record.action = (record.action + "; " if record.action else "") + raised

    def raise_margins(self, result: VerifyResult, delta: float) -> str:
        """Raise the margin of what the verifier left undecided: the clearance margin for the
        clearance pass's boxes, the tension margin (from ``delta``, the proposal's) for the wrench
        pass's, and when there is no clearance pass. What was raised ("" when what is undecided
        has its margin at its largest)."""
        clearance = result.clearance is not None and result.clearance.verdict == "unknown"
        wrench = len(result.undecided) > (result.clearance.stats.undecided if result.clearance is not None else 0)
        raised = []
        if clearance:
            req = self.spec.requirements.clearance
            scale = min(d for d in (req.cables, req.platform) if d is not None)
            if self.clearance_margin < MAX_CLEARANCE * scale:
                grown = max(self.clearance_margin * self.opt.delta_growth, CLEARANCE_STEP * scale)
                self.clearance_margin = min(MAX_CLEARANCE * scale, grown)
                raised.append(f"clearance margin raised to {self.clearance_margin:g} m")
        if (wrench or not clearance) and delta < self.opt.max_delta:
            self.delta = min(self.opt.max_delta, max(delta * self.opt.delta_growth, DELTA_STEP))
            raised.append(f"margin raised to {self.delta:g}")
        return "; ".join(raised)

    def close_gap(self, last_iteration: int) -> str:
        """After a certified design: bisect the margin between the last one that failed and the
        last certified one (each margin's first proposal warm-started from the relaxed design, its
        retries from the previous proposal), until the certified objective is within
        ``options.gap`` of the sampled relaxation, the margins meet with no sample added since the
        failure, or a budget ends. Why it stopped."""
        failed, certified = self.opt.min_delta, self.delta
        retries, failed_with = 0, _signature(self.samples)
        while True:
            if self.stop_reason(last_iteration) is not None:
                return "budget"
            best = self.start_best
            relaxed = self.relax(best[1], self.start_label)
            if relaxed is not None and _gap(best[0], relaxed) <= self.opt.gap:
                return "gap"
            if certified - failed <= self.opt.delta_resolution:
                retry = _stale(failed, failed_with, self.samples, self.opt.min_delta)
                if retry is None:
                    return "margins met"
                failed, failed_with = retry
            if retries == 0:
                self.delta = 0.5 * (failed + certified)
                self.from_relaxation()
            # else: warm from the last proposal, which the new samples cut off (the exchange
            # follows one design at one margin instead of jumping between basins).
            record, sol, result = self.step("close")
            if sol is not None:
                self.x = sol.x
            if result is not None and result.verdict == "true":
                certified, retries = self.delta, 0
                record.action = f"certified at margin {self.delta:g}"
                # A failure met with fewer samples is retried now rather than approached by
                # bisection (planar-6: 0.015, 0.0125, ... 0.0100781 certified over the samples
                # that 0.01 lacked when it failed).
                failed, failed_with = _stale(failed, failed_with, self.samples, self.opt.min_delta) or (failed, failed_with)
                twin = self.twin_of(self.start_best[1])
                if twin is not None:
                    return f"joined start {twin}"
            elif result is not None and record.added and retries < self.opt.retries:
                retries += 1  # the same margin again, with the new samples
            else:
                failed, retries, failed_with = self.delta, 0, _signature(self.samples)
                record.action = (record.action + "; " if record.action else "") + f"margin {self.delta:g} not certified"

    def from_relaxation(self) -> None:
        """Warm-start the next proposal from the start's relaxed design (its tensions too, where
        the samples have not changed since): the relaxation may have left the certified design's
        basin for a lower one, which proposals from the certified design never reach (planar-6:
        certified 0.415 while designs near the relaxation's 0.339 certify at about 0.35, see
        docs/synthesis.md). From the certified design when there is no relaxed one."""
        relaxed = self.relaxed_solution.get(self.start_label)
        if relaxed is None:
            self.x = self.start_best[1]
            return
        self.x = relaxed.x
        for s, t in zip(self.samples, relaxed.tensions):
            s.tensions = t

    def relax(self, x0: np.ndarray, label: str) -> float | None:
        """The sampled relaxation: the NLP at margin 0 over the samples so far, from x0 (every
        design feasible for the requirements satisfies it, so a local optimum of it estimates
        from below what a certified design can reach: an estimate, not a rigorous bound).
        Its own failing points join the samples, up to ``relax_rounds`` times, tightening it.
        Solved again only when the samples have changed since the last time for start ``label``."""
        key = (label, _signature(self.samples))
        if key in self.relaxed:
            return self.relaxed[key]
        # Warm from the start's last relaxed design: the relaxation follows one basin as samples
        # are added (its value can only rise there), instead of jumping with each certified design.
        if label in self.relaxed_solution:
            x0 = self.relaxed_solution[label].x
        value = None
        for _ in range(self.opt.relax_rounds):
            if self.remaining() <= 0 or self.cancel():
                break
            t0 = time.perf_counter()
            nlp = Nlp(self.layout, self.samples, self.vertices, 0.0)
            sol = nlp.solve(nlp.initial(x0), self.opt.ipopt, wall_time=self.remaining())
            self.timing.build_seconds += time.perf_counter() - t0 - sol.seconds
            self.timing.ipopt_seconds += sol.seconds
            self.timing.nlp_solves += 1
            self.check_wall_time(sol)
            if not sol.success:
                break
            value = sol.objective
            self.relaxed_solution[label] = sol
            # Where the relaxed design fails, found by the verifier (its witness, failing points of
            # its undecided boxes, the probe grid), joins the samples: a tighter relaxation, and
            # samples the margin's proposals need too.
            if not self.add_relaxed_failures(self.layout.problem(sol.x)):
                break
        if value is None and label in self.relaxed_solution and (self.remaining() <= 0 or self.cancel()):
            # A budget ended the run before this solve: the last relaxation solved for the start
            # (over fewer samples: in its basin no higher, so the gap reported is not understated).
            return self.relaxed_solution[label].objective
        self.relaxed[(label, _signature(self.samples))] = value
        return value

    def add_relaxed_failures(self, problem: solver.Problem) -> list[S.Sample]:
        """Add the poses where a relaxed design fails outright to the samples: the verifier's
        witness, failing centres of its undecided boxes, the probe grid; when none of them is new
        at one resolution, the undecided boxes are verified again at a finer one, down to the
        finest (RELAXATION_BOXES each: a witness is sought, not a proof), and then a finer grid is
        tested. A relaxed design that fails only between coarse boxes keeps the relaxation low
        (planar-6: a relaxed 0.331 failed at 7 poses of a 15-point grid, none of them found at
        eps 0.04). The samples added (none when the design is certified)."""
        eps = [float(self.opt.eps_position), float(self.opt.eps_orientation)]
        probed = self.probe(problem) if self.opt.probe else None
        result = None
        while True:
            t0 = time.perf_counter()
            result = solver.verify(
                problem,
                eps_position=eps[0],
                eps_orientation=eps[1],
                max_boxes=RELAXATION_BOXES,
                threads=self.opt.threads,
                resume=result,
                cancel=self.cancel,
            )
            self.timing.verify_seconds += time.perf_counter() - t0
            self.calls += 1
            if result.verdict == "true":
                return []  # the relaxed design is certified itself: nothing left to tighten
            added = [c for c in self.new_samples(problem, result, probed, level=0.0) if S.merge(self.samples, c, self.scale)]
            if added:
                return added
            finer = _finer(eps, self.finest(), self.used)
            if result.verdict != "unknown" or finer == eps or self.cancel() or self.remaining() <= 0:
                break
            eps = finer
        # A design on the boundary of the samples that fails between them, in no box tested.
        failing = S.failing(problem, S.grid(self.ws_lo, self.ws_hi, RELAXATION_PROBE), self.vertices, "probe")
        chosen = S.spread(failing, self.samples, self.scale, self.opt.max_new_samples)
        return [c for c in chosen if S.merge(self.samples, c, self.scale)]

    def twin_of(self, x: np.ndarray) -> str | None:
        """Another start that certified design x (within SAME_DESIGN of each range) before: from
        there this start would retrace its steps."""
        width = np.where(self.layout.ub > self.layout.lb, self.layout.ub - self.layout.lb, 1.0)
        for label, y in self.certified_designs:
            if label != self.start_label and np.max(np.abs(x - y) / width) < SAME_DESIGN:
                return label
        return None

    def distinct_starts(self) -> list[tuple[str, np.ndarray]]:
        """The start points whose first NLP solution (at the first margin, over the first samples)
        is a design no earlier start reached: the others would retrace it, and are recorded as
        ``same_optimum`` without being taken further."""
        points = self.start_points()
        if len(points) == 1:
            return points
        t0 = time.perf_counter()
        nlp = Nlp(self.layout, self.samples, self.vertices, float(self.opt.delta))
        width = np.where(self.layout.ub > self.layout.lb, self.layout.ub - self.layout.lb, 1.0)
        reached: list[tuple[str, np.ndarray]] = []
        out, solving = [], 0.0
        for label, x0 in points:
            if self.cancel():
                break
            sol = nlp.solve(nlp.initial(x0, fresh=True), self.opt.ipopt, wall_time=self.remaining())
            solving += sol.seconds
            self.timing.nlp_solves += 1
            self.check_wall_time(sol)
            twin = next((t for t, y in reached if sol.success and np.max(np.abs(sol.x - y) / width) < SAME_START), None)
            if twin is not None:
                self.starts.append(StartOutcome(start=label, status="same_optimum", certified=False, stopped=f"as start {twin}"))
                continue
            if sol.success:
                reached.append((label, sol.x))
            out.append((label, sol.x if sol.success else x0))
        self.timing.ipopt_seconds += solving
        self.timing.build_seconds += time.perf_counter() - t0 - solving
        return out

    def relaxed_starts(self) -> list[tuple[str, np.ndarray]]:
        """The sampled relaxation from ``relax_starts`` random designs (drawn from the seed) over
        the samples of the first certificates: a relaxed design lower than the best certified one
        by more than ``gap`` lies in a basin no start reached, and becomes a start (the lowest
        one only, its tensions kept). Every relaxed design also makes the relaxation a lower,
        more global estimate."""
        if self.opt.relax_starts == 0:
            return []
        best = self.certified_best[0]
        nlp = Nlp(self.layout, self.samples, self.vertices, 0.0)
        lowest: Solution | None = None
        for k in range(self.opt.relax_starts):
            if self.stop_reason(self.iteration + 1) is not None:
                break
            x0 = self.layout.random(np.random.default_rng([self.opt.seed, 1000 + k]))
            sol = nlp.solve(nlp.initial(x0, fresh=True), self.opt.ipopt, wall_time=self.remaining())
            self.timing.build_seconds += nlp.build_seconds
            self.timing.ipopt_seconds += sol.seconds
            self.timing.nlp_solves += 1
            self.check_wall_time(sol)
            if sol.success and (lowest is None or sol.objective < lowest.objective):
                lowest = sol
        if lowest is None or _gap(best, lowest.objective) <= self.opt.gap:
            return []
        self.relaxed_solution["relaxed"] = lowest
        for s, t in zip(self.samples, lowest.tensions):
            s.tensions = t
        return [("relaxed", lowest.x)]

    def start_points(self) -> list[tuple[str, np.ndarray]]:
        """The starts: the spec's design (or a random one, ``start: random``), then designs drawn
        from the seed: one near the first (perturbed by a tenth of each range), the others uniform."""
        first = self.x.copy()  # chosen in __init__
        out = [(self.opt.start, first)]
        for k in range(1, self.opt.starts):
            rng = np.random.default_rng([self.opt.seed, k])
            if k == 1:
                width = self.layout.ub - self.layout.lb
                x = np.clip(first + 0.1 * width * rng.uniform(-1.0, 1.0, size=first.size), self.layout.lb, self.layout.ub)
                out.append(("perturbed", x))
            else:
                out.append((f"random-{k - 1}", self.layout.random(rng)))
        return out

    def run(self) -> SynthesisResult:
        """The search, and its result; interrupted (Ctrl-C, SIGTERM as KeyboardInterrupt), the
        result of what was found so far, ``stopped_by: interrupted``."""
        try:
            return self.search()
        except KeyboardInterrupt:
            self.stopped_by = "interrupted"
            if self.certified_best is not None:
                _, x, sol, result = self.certified_best
                self.best = (x, sol, result)
                return self.result("certified", "interrupted")
            return self.result("cancelled", "interrupted")

    def search(self) -> SynthesisResult:
        """Every distinct start to its first certified design; then the gap closed for the best
        of them, and for each other one whose relaxation could still beat the best certified
        design (a start whose relaxation is above it cannot)."""
        self.seed_tensions()
        status, reason = "iteration_limit", f"{self.opt.max_iterations} iterations used"
        found: list[tuple[str, tuple[float, np.ndarray, Solution, VerifyResult]]] = []
        outcomes: dict[str, StartOutcome] = {}
        distinct = self.distinct_starts()
        for label, x0 in distinct:
            self.start_label, self.x, self.delta = label, x0, float(self.opt.delta)
            self.start_best, self.fresh = None, True
            status, reason = self.first_certificate(self.iteration + self.opt.max_iterations)
            outcomes[label] = StartOutcome(start=label, status=status, certified=self.start_best is not None)
            if self.start_best is not None:
                found.append((label, self.start_best))
            if status in ("cancelled", "time_limit"):
                break
        # Every start reaching one optimum says the NLP has one basin here (spatial-8): the
        # relaxation's random starts would cost solves at every sample for nothing.
        multimodal = len(distinct) > 1 or self.opt.starts == 1
        if found and multimodal and status not in ("cancelled", "time_limit"):
            for label, x0 in self.relaxed_starts():
                self.start_label, self.x, self.delta = label, x0, float(self.opt.delta)
                self.start_best, self.fresh = None, False
                status, reason = self.first_certificate(self.iteration + self.opt.max_iterations)
                outcomes[label] = StartOutcome(start=label, status=status, certified=self.start_best is not None)
                if self.start_best is not None:
                    found.append((label, self.start_best))
                if status in ("cancelled", "time_limit"):
                    break
        # The gap is closed first where the relaxation is lowest: a start whose certified design
        # is worse may sit in a better basin (planar-6), and proposals follow its relaxed design.
        relaxations = {label: self.relax(best[1], label) for label, best in found}
        for label, best in sorted(found, key=lambda item: (_or_inf(relaxations[item[0]]), item[1][0])):
            self.start_label, self.start_best, self.delta = label, best, best[2].delta
            outcome = outcomes[label]
            if self.stop_reason(self.iteration + 1) is not None:
                outcome.stopped = "budget"
            elif best is not self.certified_best and (self.relax(best[1], label) or -np.inf) >= self.certified_best[0]:
                outcome.stopped = "its relaxation is above the best certified design"
            else:
                outcome.stopped = self.close_gap(self.iteration + self.opt.max_iterations)
            outcome.objective, outcome.delta = self.start_best[0], self.start_best[2].delta
            self.start_designs.append((label, self.start_best[1]))
        order = [label for label, _ in self.start_points()] + ["relaxed"]
        self.starts = sorted(self.starts + list(outcomes.values()), key=lambda o: order.index(o.start))
        if self.certified_best is not None:
            status = "certified"
            _, x, sol, result = self.certified_best
            self.best = (x, sol, result)
            # The relaxation over every sample gathered, from each start's certified design: the
            # lowest of these local optima is the one reported.
            values = [self.relax(d, label) for label, d in self.start_designs]
            values = [v for v in values if v is not None]
            self.relaxation = min(values) if values else None
        return self.result(status, reason)

    def check_wall_time(self, sol: Solution) -> None:
        """Ipopt stopped by its wall-clock limit: a budget cut the run short (say so, and stop)."""
        if sol.status == "Maximum_WallTime_Exceeded":
            self.cut_short = "time limit reached inside Ipopt"

    def result(self, status: str, reason: str) -> SynthesisResult:
        certified = status == "certified"
        x, sol, verification = self.best
        problem = self.layout.problem(x)
        self.timing.total_seconds = time.monotonic() - self.started
        self.report("done", sol.objective if sol else None, verdict=verification.verdict if verification else None)
        gap = None if not certified or self.relaxation is None else _gap(sol.objective, self.relaxation)
        if certified:
            eps_p, eps_o = verification.eps_position, verification.eps_orientation
            eps = f"{eps_p:g} m" + (f", {eps_o:g} rad" if self.spec.robot.info.orientation_indices else "")
            clear = " and clear (the clearance requirements)" if self.spec.requirements.clearance is not None else ""
            message = (
                f"certified: every pose of the workspace is wrench-feasible{clear} for every geometry within "
                f"tolerance (solver.verify: true at eps {eps})"
            )
            if gap is not None:
                message += (
                    f"; certified {sol.objective:.6g}, sampled relaxation {self.relaxation:.6g}, gap {100 * gap:.2g} % "
                    "(the relaxation is a local optimum at margin 0 over the samples, not a rigorous bound)"
                )
        else:
            message = f"{NO_DESIGN} ({reason}); the best candidate is marked certified: false"
        return SynthesisResult(
            problem_fingerprint=problem.fingerprint(),
            spec_fingerprint=spec_fingerprint(self.spec),
            software=software_version(),
            name=self.spec.name,
            spec=self.spec.model_dump(exclude_unset=True),
            certified=certified,
            status=status,
            message=message,
            problem=problem.to_dict(),
            design=self.layout.named(x),
            objective=sol.objective if sol else None,
            terms=sol.terms if sol else {},
            delta=sol.delta if sol else self.delta,
            eps_position=verification.eps_position if verification else self.eps[0],
            eps_orientation=verification.eps_orientation if verification else self.eps[1],
            relaxation=self.relaxation if certified else None,
            gap=gap,
            starts=self.starts,
            starts_certified=sum(o.certified for o in self.starts),
            stopped_by=self.stopped_by,
            iterations=len(self.history),
            verifier_calls=self.calls,
            samples=len(self.samples),
            timing=self.timing,
            verification=Verification.of(verification) if verification else None,
            centre_tensions=_centre_tensions(problem, self.vertices),
            history=self.history,
        ).sealed()


def _signature(samples: list[S.Sample]) -> int:
    """Grows whenever a sample, a vertex or a clearance check is added (none is ever removed)."""
    return sum(1 + len(s.vertices) + len(s.checks) for s in samples)


def _stale(failed: float, failed_with: int, samples: list[S.Sample], min_delta: float) -> tuple[float, int] | None:
    """The failed margin of a bisection, halved, with the samples' signature, when samples were
    added since it failed (a margin fails for want of samples as often as for want of room:
    planar-6 fails at 0.01 first and certifies at 0.005 later); None when it is still current
    or already the smallest margin."""
    if failed <= min_delta or _signature(samples) == failed_with:
        return None
    return max(min_delta, 0.5 * failed), _signature(samples)


def _finer(eps: list[float], finest: list[float], used: list[bool]) -> list[float]:
    """The next resolution when refining: halved (down to the finest) in the coordinates farthest
    from their finest, as a ratio, so that the boxes soon take the shape of the finest proof's.
    The verifier splits the coordinate widest relative to its eps; halving every eps alike from
    0.05 m, 0.05 rad towards 0.0015625 m, 0.00625 rad split the angles too early (spatial-8 at
    +-0.1 rad: 276,000 boxes for one proof, 57,000 this way, 51,000 at the finest from scratch).
    A coordinate not ``used`` (no free angle in the workspace) is halved at every step, as before."""
    ratios = [e / f for e, f in zip(eps, finest)]
    top = max(r for r, u in zip(ratios, used) if u)
    return [max(e / 2, f) if r > top / 2 or not u else e for e, f, r, u in zip(eps, finest, ratios, used)]


def _or_inf(value: float | None) -> float:
    return np.inf if value is None else value


def _gap(certified: float, relaxation: float) -> float:
    """Relative distance of a certified objective above the sampled relaxation (0 if below)."""
    return max(0.0, certified - relaxation) / max(abs(relaxation), 1e-12)


def _volume(result: VerifyResult) -> float:
    """Volume of the undecided boxes (over the non-degenerate axes)."""
    return sum(b.volume() for b in result.undecided)


def _centre_tensions(problem: solver.Problem, vertices: np.ndarray) -> list[list[float] | None]:
    """Centred tensions at the workspace's centre, per wrench vertex (None where infeasible)."""
    centre = [0.5 * (a + b) for a, b in zip(problem.workspace.min, problem.workspace.max)]
    out = []
    for v in vertices:
        try:
            r = solver.tension_distribution(problem, centre, v.tolist(), "centred")
        except solver.WfwError:
            return []
        out.append(r.tensions)
    return out


def _cancel_check(cancel: Any) -> Callable[[], bool]:
    if cancel is None:
        return lambda: False
    if hasattr(cancel, "is_set"):
        return cancel.is_set
    return lambda: bool(cancel())


def synthesize(
    spec: Spec | dict | str, *, progress: ProgressCallback | None = None, cancel: Any = None
) -> SynthesisResult:
    """Run the exchange loop on a spec (a model, a dict or a file) until a design is certified
    or a budget runs out. ``progress`` receives :class:`SynthesisProgress` reports; ``cancel``
    is a callable returning True (or a threading.Event) to stop early."""
    return _Run(load_spec(spec), progress, cancel).run()
