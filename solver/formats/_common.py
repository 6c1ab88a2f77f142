"""What the CASPR and WireX readers and writers share: a guarded XML parser that keeps line numbers,
errors that name the element, the import report, the fill-in rules for what a file lacks, and the
``<wfw>`` element that carries what the foreign format has no place for.

Nothing here knows either format; see ``docs/formats.md``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.parsers import expat

from solver.errors import OptionError, ProblemError
from solver.problem import KINDS, MAX_CABLES, Problem

#: What a file that says nothing about tensions gets: WireLib's own defaults (CRobotData: fmin = 1 N,
#: fmax = 10 N), the values WireX itself assumes for such a file.
DEFAULT_TENSIONS = (1.0, 10.0)

#: Version of the ``<wfw>`` element written by ``export``.
WFW_ELEMENT_VERSION = "1"


# --- errors ---------------------------------------------------------------------------------------
class XmlDoc:
    """A parsed XML file: its root and the line on which each element starts (for error messages)."""

    def __init__(self, path: str, root: ET.Element, lines: dict[int, int]):
        self.path = path
        self.root = root
        self._lines = lines

    def line(self, el: ET.Element) -> int | None:
        return self._lines.get(id(el))

    def where(self, el: ET.Element, label: str | None = None) -> str:
        """``<cable_ideal name="cable 3"> (line 42)``: how an error names an element."""
        text = label if label is not None else f"<{el.tag}>"
        line = self.line(el)
        return f"{text} (line {line})" if line else text

    def error(self, el: ET.Element | None, msg: str, label: str | None = None) -> ProblemError:
        loc = "" if el is None else self.where(el, label)
        return ProblemError.single(msg, loc=loc, path=self.path)


def label(el: ET.Element, *keys: str) -> str:
    """``<chain id="3">``: the tag with the first identifying attribute it has."""
    for key in keys:
        if key in el.attrib:
            return f'<{el.tag} {key}="{el.attrib[key]}">'
    return f"<{el.tag}>"


def one(doc: XmlDoc, parent: ET.Element, tag: str, lbl: str) -> ET.Element | None:
    """The child ``<tag>`` of ``parent``, or None; two of them is an error (one would be lost)."""
    found = parent.findall(tag)
    if len(found) > 1:
        raise doc.error(found[1], f"{len(found)} <{tag}> elements where one is expected", f"{lbl}/<{tag}>")
    return found[0] if found else None


# --- a guarded XML parser -------------------------------------------------------------------------
class _Refused(Exception):
    pass


def parse_xml(path: str | Path) -> XmlDoc:
    """Parse ``path`` with the standard library's expat into an ``xml.etree`` tree.

    Files from other tools are untrusted: entity declarations (the "billion laughs" and external
    entity attacks), internal DTD subsets and external entity references are refused; a plain
    ``<!DOCTYPE x SYSTEM "x.dtd">`` line (CASPR writes one) is allowed and its DTD is never read.
    """
    path = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ProblemError.single(f"cannot read file: {exc.strerror or exc}", path=path) from None
    builder = ET.TreeBuilder()
    lines: dict[int, int] = {}
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)

    def start(tag: str, attrs: dict[str, str]) -> None:
        el = builder.start(tag, attrs)
        lines[id(el)] = parser.CurrentLineNumber

    def doctype(name: str, system_id: Any, public_id: Any, has_internal_subset: int) -> None:
        if has_internal_subset:
            raise _Refused(f"<!DOCTYPE {name} [...]> with an internal DTD subset is refused (entity expansion)")

    def entity(name: str, *_: Any) -> None:
        raise _Refused(f"entity declaration <!ENTITY {name} ...> is refused (entity expansion)")

    def external(*_: Any) -> int:
        raise _Refused("external entity references are refused")

    def skipped(name: str, *_: Any) -> None:
        raise _Refused(f"entity reference &{name}; is refused (only the XML built-in entities are allowed)")

    parser.StartElementHandler = start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    parser.UnparsedEntityDeclHandler = lambda name, *_: entity(name)
    parser.ExternalEntityRefHandler = external
    parser.SkippedEntityHandler = skipped
    try:
        parser.Parse(data, True)
    except _Refused as exc:
        raise ProblemError.single(f"line {parser.CurrentLineNumber}: {exc}", path=path) from None
    except expat.ExpatError as exc:
        msg = f"malformed XML at line {exc.lineno}, column {exc.offset + 1}: {expat.ErrorString(exc.code)}"
        raise ProblemError.single(msg, path=path) from None
    return XmlDoc(path, builder.close(), lines)


# --- reading values -------------------------------------------------------------------------------
def number(doc: XmlDoc, el: ET.Element, text: str | None, what: str, lbl: str | None = None) -> float:
    """A finite number, or an error naming the element and what was expected."""
    try:
        v = float((text or "").strip())
    except ValueError:
        raise doc.error(el, f"{what}: expected a number, got {text!r}", lbl) from None
    if not math.isfinite(v):
        raise doc.error(el, f"{what}: expected a finite number, got {text!r}", lbl)
    return v


def vector(doc: XmlDoc, el: ET.Element, text: str | None, n: int, what: str, lbl: str | None = None) -> list[float]:
    parts = (text or "").replace(",", " ").split()
    if len(parts) != n:
        raise doc.error(el, f"{what}: expected {n} numbers, got {text!r}", lbl)
    return [number(doc, el, t, what, lbl) for t in parts]


def fmt(v: float) -> str:
    """Shortest text that reads back as the same float."""
    return repr(float(v))


def fmt_vec(vs: Sequence[float]) -> str:
    return " ".join(fmt(v) for v in vs)


# --- the import report and the fill-in rules --------------------------------------------------------
@dataclass
class Report:
    """What an import did besides copying: the kind chosen, values filled in, elements ignored."""

    kind: str = ""
    filled: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [f"kind: {self.kind}"] if self.kind else []
        out += [f"filled in: {s}" for s in self.filled]
        out += [f"note: {s}" for s in self.notes]
        return out


def parse_pair(text: str, option: str) -> tuple[float, float]:
    """``--tensions MIN,MAX``."""
    try:
        values = [float(t) for t in text.replace(",", " ").split()]
    except ValueError:
        raise OptionError(option, f"expected MIN,MAX (two numbers), got {text!r}") from None
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise OptionError(option, f"expected MIN,MAX (two finite numbers), got {text!r}")
    return values[0], values[1]


def parse_box(text: str, n: int, names: Sequence[str], option: str) -> tuple[list[float], list[float]]:
    """``LO1,...,LOn:HI1,...,HIn``, or ``H1,...,Hn`` for the symmetric box [-H, H]."""
    halves = text.split(":")
    if len(halves) > 2:
        raise OptionError(option, f"expected MIN:MAX (each {n} comma-separated numbers), got {text!r}")
    vecs = []
    for half in halves:
        try:
            vals = [float(t) for t in half.replace(",", " ").split()]
        except ValueError:
            raise OptionError(option, f"expected numbers, got {half!r}") from None
        if len(vals) != n:
            raise OptionError(option, f"expected {n} values ({', '.join(names)}), got {len(vals)} in {half!r}")
        if not all(math.isfinite(v) for v in vals):
            raise OptionError(option, f"values must be finite, got {half!r}")
        vecs.append(vals)
    if len(vecs) == 1:
        return [-abs(v) + 0.0 for v in vecs[0]], [abs(v) for v in vecs[0]]  # + 0.0: no -0.0
    return vecs[0], vecs[1]


WRENCH_NAMES = {kind: info.wrench_names for kind, info in KINDS.items()}


@dataclass
class Options:
    """Values given on the command line (or by a caller); each overrides what the file says."""

    tensions: str | tuple[float, float] | None = None
    wrenches: str | tuple[Sequence[float], Sequence[float]] | None = None
    workspace: str | tuple[Sequence[float], Sequence[float]] | None = None
    name: str | None = None

    def tensions_pair(self) -> tuple[float, float] | None:
        if self.tensions is None:
            return None
        if isinstance(self.tensions, str):
            return parse_pair(self.tensions, "tensions")
        return float(self.tensions[0]), float(self.tensions[1])

    def box(self, which: str, kind: str) -> tuple[list[float], list[float]] | None:
        value = getattr(self, which)
        if value is None:
            return None
        info = KINDS[kind]
        names = WRENCH_NAMES[kind] if which == "wrenches" else info.pose_names
        if isinstance(value, str):
            return parse_box(value, info.n, names, which)
        lo, hi = [float(v) for v in value[0]], [float(v) for v in value[1]]
        if len(lo) != info.n or len(hi) != info.n:
            raise OptionError(which, f"expected {info.n} values ({', '.join(names)}) for kind {kind}")
        return lo, hi


@dataclass
class Partial:
    """A problem as read from a file, before the fill-in: ``None`` where the file said nothing."""

    kind: str
    anchors: list[list[float]]
    attachments: list[list[float]] | None
    name: str | None = None
    tau_min: list[float] | None = None
    tau_max: list[float] | None = None
    tensions_source: str = ""
    wrenches: tuple[list[float], list[float]] | None = None
    wrenches_source: str = ""
    workspace: tuple[list[float], list[float]] | None = None
    workspace_source: str = ""
    tolerance: dict[str, float] | None = None
    clearance: dict[str, float] | None = None
    platform: list[list[float]] | None = None
    cables_where: str = ""  # the element holding the cables, for errors about their number
    cables_what: str = "cables"  # what the format calls them


def _uniform(values: list[float]) -> float | list[float]:
    return values[0] if all(v == values[0] for v in values) else values


def _overriding(source: str) -> str:
    return f" (instead of the file's, from {source})" if source else ""


def complete(part: Partial, opts: Options, report: Report, path: str) -> Problem:
    """Fill in what the file lacks (options first, then the documented defaults), validate, report."""
    kind, m = part.kind, len(part.anchors)
    info = KINDS[kind]
    report.kind = kind
    if m < info.n or m > MAX_CABLES:
        need = f"at least {info.n}" if m < info.n else f"at most {MAX_CABLES} (the solver core's limit)"
        raise ProblemError.single(
            f"{m} {part.cables_what}, but a robot of kind {kind} needs {need} cables", loc=part.cables_where, path=path
        )
    # tensions
    pair = opts.tensions_pair()
    if pair is not None:
        tau_min, tau_max = [pair[0]] * m, [pair[1]] * m
        report.notes.append("tensions from --tensions" + _overriding(part.tensions_source))
    else:
        tau_min = part.tau_min
        tau_max = part.tau_max
        if tau_min is None:
            tau_min = [DEFAULT_TENSIONS[0]] * m
            report.filled.append(f"tensions.min = {DEFAULT_TENSIONS[0]:g} N (the file has none; give --tensions)")
        if tau_max is None:
            tau_max = [DEFAULT_TENSIONS[1]] * m
            report.filled.append(f"tensions.max = {DEFAULT_TENSIONS[1]:g} N (the file has none; give --tensions)")
        if part.tensions_source:
            report.notes.append(f"tensions from {part.tensions_source}")
    # wrenches
    box = opts.box("wrenches", kind)
    if box is not None:
        report.notes.append("wrenches from --wrenches" + _overriding(part.wrenches_source))
    else:
        box = part.wrenches
        if box is None:
            box = ([0.0] * info.n, [0.0] * info.n)
            report.filled.append(
                f"wrenches = 0 ({', '.join(WRENCH_NAMES[kind])}: no external wrench; the file has none; give --wrenches)"
            )
        elif part.wrenches_source:
            report.notes.append(f"wrenches from {part.wrenches_source}")
    wrenches = box
    # workspace
    box = opts.box("workspace", kind)
    if box is not None:
        report.notes.append("workspace from --workspace" + _overriding(part.workspace_source))
    else:
        box = part.workspace
        if box is None:
            d = info.space_dim
            centre = [(min(a[k] for a in part.anchors) + max(a[k] for a in part.anchors)) / 2 + 0.0 for k in range(d)]
            pose = centre + [0.0] * (info.n - d)
            box = (list(pose), list(pose))
            report.filled.append(
                f"workspace = the single pose ({', '.join(f'{v:g}' for v in pose)}): the centre of the anchors' "
                "bounding box, angles 0 (the file has none; give --workspace)"
            )
        elif part.workspace_source:
            report.notes.append(f"workspace from {part.workspace_source}")
    workspace = box
    robot: dict[str, Any] = {"kind": kind, "anchors": part.anchors}
    if part.attachments is not None:
        robot["attachments"] = part.attachments
    if part.tolerance is not None:
        robot["tolerance"] = part.tolerance
    data: dict[str, Any] = {
        "robot": robot,
        "tensions": {"min": _uniform(list(tau_min)), "max": _uniform(list(tau_max))},
        "wrenches": {"min": list(wrenches[0]), "max": list(wrenches[1])},
        "workspace": {"min": list(workspace[0]), "max": list(workspace[1])},
    }
    if part.clearance is not None:
        data["clearance"] = part.clearance
    if part.platform is not None:
        data["platform"] = {"vertices": part.platform}
    name = opts.name if opts.name is not None else part.name
    if name:
        data = {"name": name, **data}
    return Problem.from_dict(data, path=path)


# --- the <wfw> element: what the foreign format has no place for -----------------------------------
def wfw_element(problem: Problem, parts: Sequence[str]) -> ET.Element:
    """``<wfw version="1">`` with the listed parts (tensions, wrenches, workspace, tolerance)."""
    el = ET.Element("wfw", {"version": WFW_ELEMENT_VERSION, "kind": problem.kind})
    if "tensions" in parts:
        ET.SubElement(el, "tensions", {"min": fmt_vec(problem.tau_min), "max": fmt_vec(problem.tau_max)})
    if "wrenches" in parts:
        ET.SubElement(el, "wrenches", {"min": fmt_vec(problem.wrenches.min), "max": fmt_vec(problem.wrenches.max)})
    if "workspace" in parts:
        ET.SubElement(el, "workspace", {"min": fmt_vec(problem.workspace.min), "max": fmt_vec(problem.workspace.max)})
    if "tolerance" in parts:
        tol = problem.robot.tolerance
        ET.SubElement(el, "tolerance", {"anchors": fmt(tol.anchors), "attachments": fmt(tol.attachments)})
    # Clearance (docs/model.md, "Cable interference") has no place in either format: always here.
    if problem.clearance is not None:
        given = problem.clearance.model_dump(exclude_none=True)
        ET.SubElement(el, "clearance", {k: fmt(float(v)) for k, v in given.items()})
    if problem.platform is not None:
        flat = [float(x) for v in problem.platform.vertices for x in v]
        ET.SubElement(el, "platform", {"vertices": fmt_vec(flat)})
    return el


def read_wfw_element(doc: XmlDoc, el: ET.Element, part: Partial) -> None:
    """Take what our own ``<wfw>`` element holds into ``part`` (options still override it)."""
    version = el.get("version")
    if version != WFW_ELEMENT_VERSION:
        raise doc.error(el, f"unsupported <wfw> version {version!r} (this wfw reads version {WFW_ELEMENT_VERSION})")
    kind = el.get("kind")
    if kind is not None and kind != part.kind:
        raise doc.error(el, f"<wfw kind={kind!r}> does not match the robot, which is kind {part.kind}")
    m, n = len(part.anchors), KINDS[part.kind].n
    where = doc.where(el, "<wfw>")
    for tag in ("tensions", "wrenches", "workspace", "tolerance", "clearance", "platform"):
        one(doc, el, tag, "<wfw>")
    for child in el:
        lbl = f"<wfw>/<{child.tag}>"
        if child.tag in ("wrenches", "workspace", "tensions"):
            size = m if child.tag == "tensions" else n
            lo = vector(doc, child, child.get("min"), size, "min", lbl)
            hi = vector(doc, child, child.get("max"), size, "max", lbl)
            if child.tag == "tensions":
                if part.tau_min is None and part.tau_max is None:
                    part.tau_min, part.tau_max = lo, hi
                    part.tensions_source = where
            elif child.tag == "wrenches":
                part.wrenches, part.wrenches_source = (lo, hi), where
            elif part.workspace is None:
                part.workspace, part.workspace_source = (lo, hi), where
        elif child.tag == "tolerance":
            part.tolerance = {
                "anchors": number(doc, child, child.get("anchors", "0"), "anchors", lbl),
                "attachments": number(doc, child, child.get("attachments", "0"), "attachments", lbl),
            }
        elif child.tag == "clearance":
            unknown = sorted(set(child.attrib) - {"cables", "platform", "exempt"})
            if unknown:
                raise doc.error(child, f"unknown attribute {unknown[0]!r} (known: cables, platform, exempt)", lbl)
            part.clearance = {k: number(doc, child, v, k, lbl) for k, v in child.attrib.items()}
        elif child.tag == "platform":
            d = KINDS[part.kind].space_dim
            text = child.get("vertices", "")
            count = len(text.replace(",", " ").split())
            if count == 0 or count % d:
                raise doc.error(child, f"vertices: expected a multiple of {d} numbers (kind {part.kind}), got {count}", lbl)
            flat = vector(doc, child, text, count, "vertices", lbl)
            part.platform = [flat[k : k + d] for k in range(0, count, d)]
        else:
            known = "tensions, wrenches, workspace, tolerance, clearance, platform"
            raise doc.error(child, f"unknown element <{child.tag}> in <wfw> (known: {known})")


def indent_and_write(root: ET.Element, path: str | Path, doctype: str | None = None) -> None:
    ET.indent(root, space="  ")
    text = ET.tostring(root, encoding="unicode")
    head = '<?xml version="1.0" encoding="utf-8"?>\n' + (doctype + "\n" if doctype else "")
    Path(path).write_text(head + text + "\n", encoding="utf-8")
