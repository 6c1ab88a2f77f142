"""The Docker image installs its dependencies under docker/constraints.txt (exact versions), and
those pins satisfy every requirement of the wheel and of the extras the image installs, so a
dependency bump in pyproject.toml that the constraints do not follow fails here, not in a build."""

from __future__ import annotations

import re
import tomllib

from commands import ROOT
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

CONSTRAINTS = ROOT / "docker" / "constraints.txt"


def pins() -> dict[str, str]:
    out: dict[str, str] = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, version = line.partition("==")
        assert sep and re.fullmatch(r"[0-9][0-9A-Za-z.+!-]*", version), f"not an exact pin: {line!r}"
        key = canonicalize_name(name)
        assert key not in out, f"pinned twice: {name}"
        out[key] = version
    return out


def image_extras() -> list[str]:
    match = re.search(r'^ARG WFW_EXTRAS="([^"]+)"', (ROOT / "Dockerfile").read_text(), re.MULTILINE)
    assert match, "the Dockerfile names the extras it installs in ARG WFW_EXTRAS"
    return match.group(1).split(",")


def requirements(project: dict, extras: list[str]) -> list[Requirement]:
    """The wheel's requirements with these extras, self-references (wfw[...]) followed."""
    out, todo, seen = [Requirement(r) for r in project["dependencies"]], list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for text in project["optional-dependencies"][extra]:
            req = Requirement(text)
            if canonicalize_name(req.name) == "wfw":
                todo.extend(req.extras)
            else:
                out.append(req)
    return out


def test_the_dockerfile_installs_under_the_constraints_file():
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "COPY docker/constraints.txt /tmp/constraints.txt" in dockerfile
    assert '--constraint /tmp/constraints.txt "$1[${WFW_EXTRAS}]"' in dockerfile


def test_the_pins_satisfy_every_requirement_of_the_image():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = image_extras()
    assert "service" in extras  # the image runs wfw serve
    pinned = pins()
    for req in requirements(project, extras):
        name = canonicalize_name(req.name)
        assert name in pinned, f"{req.name} ({req}) has no pin in docker/constraints.txt"
        assert req.specifier.contains(pinned[name], prereleases=True), f"{req.name}=={pinned[name]} does not satisfy {req}"
