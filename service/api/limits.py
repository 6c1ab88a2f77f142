"""Per-job limits of this server: a lower bound on the resolution, upper bounds on the budgets.

Hard bounds (positive numbers) are in the models, hence in the OpenAPI document; these depend on the
server's settings and are checked here, naming the field. Budgets left out get the server's cap, so
that every job ends.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from service.api.errors import ApiError
from service.settings import Settings


def apply_limits(options: BaseModel, settings: Settings) -> dict[str, Any]:
    fields = type(options).model_fields
    data = options.model_dump(exclude_none=True)
    errors: list[dict[str, str]] = []
    for name in ("eps", "eps_position", "eps_orientation"):
        if name in data and data[name] < settings.min_eps:
            errors.append({"loc": f"options.{name}", "msg": f"must be at least {settings.min_eps:g} on this server"})
    caps = {"max_boxes": settings.max_boxes, "time_limit": settings.max_time_limit, "threads": settings.max_threads}
    for name, cap in caps.items():
        if name not in fields:
            continue
        if name in data and data[name] > cap:
            errors.append({"loc": f"options.{name}", "msg": f"must be at most {cap:g} on this server"})
        elif name != "threads":
            data.setdefault(name, cap)
    if errors:
        raise ApiError(422, "limit", "the job exceeds this server's limits", errors)
    return data
