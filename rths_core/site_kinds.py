"""What each site kind is to the model: which location field its config has and how that
maps to DOFs. The one spec both sides' kind registries (``rths_master.kinds``, the slave's)
and the config's validation use; no network, no numerics.

    actuator  ``story`` s (1-based): the specimen is story s's restoring force; DOFs
              (above, below) = (s - 1, s - 2), -1 = the ground; one actuator per story
    table     ``floor`` f (1-based): the table reproduces floor f, DOF f - 1
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SiteKindSpec:
    """A site kind's place in the model: its config's location field (``story`` counts
    stories, ``floor`` counts floors = DOFs) and whether two sites may share a location."""

    kind: str
    location: str  # "story" | "floor": the site config's field (1-based)
    exclusive: bool  # at most one site of this kind per location

    def where(self, site) -> int:
        """The site's location (1-based story or floor) from its config (model or dict)."""
        v = site.get(self.location, 1) if isinstance(site, dict) else getattr(site, self.location)
        return int(v)

    def dofs(self, site) -> tuple[int, int]:
        """(DOF the site acts on, the DOF below it or -1 = the ground; a floor: -1)."""
        w = self.where(site)
        return (w - 1, w - 2) if self.location == "story" else (w - 1, -1)

    def tested_story(self, site) -> int | None:
        """The 0-based story whose restoring force this site measures (None: none)."""
        return self.where(site) - 1 if self.location == "story" else None

    def limit(self, n_stories: int, n_dof: int) -> tuple[int, str]:
        """How many locations the model has and their name, e.g. (3, '3 stories')."""
        if self.location == "story":
            return n_stories, f"{n_stories} stor{'y' if n_stories == 1 else 'ies'}"
        return n_dof, f"{n_dof} floor(s)"

    def beyond(self, name: str, site, n_stories: int, n_dof: int) -> str | None:
        """The error of site ``name`` placed beyond the model's locations, else None."""
        most, what = self.limit(n_stories, n_dof)
        w = self.where(site)
        return f"sites.{name}.{self.location} = {w}: the model has {what}" if w > most else None


SPECS: dict[str, SiteKindSpec] = {
    "actuator": SiteKindSpec("actuator", "story", exclusive=True),
    "table": SiteKindSpec("table", "floor", exclusive=False),
}


def spec(kind: str) -> SiteKindSpec:
    """The spec of ``kind``; an unknown kind is an error naming the known ones."""
    try:
        return SPECS[kind]
    except KeyError:
        raise ValueError(f"unknown site kind {kind!r} (known: {', '.join(SPECS)})") from None
