"""Dimensional synthesis with the verifier as the only judge.

An NLP (casadi, Ipopt) over the design variables, with tension variables at a finite set of sample
poses, proposes a geometry; :func:`solver.verify` answers; a ``false`` witness becomes a new
sample, ``unknown`` refines, ``true`` ends with a certified design (``docs/architecture.md``)::

    from synthesis import Spec, synthesize, write_outputs
    result = synthesize(Spec.load("examples/synthesis/planar-4.yaml"))
    write_outputs(result, "out/planar-4")      # design.yaml re-checks with `wfw verify`
"""

from synthesis.results import Iteration, SynthesisProgress, SynthesisResult
from synthesis.spec import Spec, load_spec

__all__ = [
    "NO_DESIGN",
    "Iteration",
    "Spec",
    "SynthesisProgress",
    "SynthesisResult",
    "load_spec",
    "synthesize",
    "write_outputs",
]


def __getattr__(name: str):
    # The loop needs casadi (the synth extra); the spec and result models do not, and the service
    # imports them without it (a synthesize job is then unavailable, not an import error).
    if name in ("NO_DESIGN", "synthesize"):
        from synthesis import loop

        return getattr(loop, name)
    raise AttributeError(f"module 'synthesis' has no attribute {name!r}")


def write_outputs(*args, **kwargs):
    from synthesis.output import write_outputs as _write

    return _write(*args, **kwargs)
