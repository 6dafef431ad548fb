"""The recorder node's parameters: where bags go, what they hold, how they are compressed."""

from __future__ import annotations

from dataclasses import dataclass

from craft_ros.bags.reader import STAMPED_TYPES
from craft_ros.bags.writer import Compression
from craft_ros.errors import ConfigError
from msgs_py import contract as c
from nodes.parameters import param


@dataclass(frozen=True)
class RecorderConfig:
    """Parameters of the recorder node."""

    out_dir: str = "bags"
    topics: tuple[str, ...] = ()  # empty = every recorded contract topic
    compression: Compression = param(Compression.ZSTD, "MCAP chunk compression of each bag")
    progress_period_s: float = 0.02
    index: bool = param(True, "append each closed bag to out_dir/episodes.jsonl (off on a Ray "
                              "cluster: the head writes the index of a shared directory)")

    def __post_init__(self) -> None:
        unknown = [t for t in self.topics if t not in c.TOPICS_BY_NAME]
        if unknown:
            raise ConfigError(f"topics not in the contract: {', '.join(unknown)}")
        if self.progress_period_s <= 0:
            raise ConfigError(f"progress_period_s must be > 0, got {self.progress_period_s}")

    @property
    def recorded(self) -> tuple[c.Topic, ...]:
        """Topics to record; /craft/episode and /craft/stage are always among them."""
        names = self.topics or tuple(t.name for t in c.RECORDED_TOPICS)
        names = tuple(dict.fromkeys((*names, c.EPISODE.name, c.STAGE.name)))
        return tuple(c.TOPICS_BY_NAME[n] for n in names)

    @property
    def periodic(self) -> tuple[str, ...]:
        """Recorded topics that come on a rate grid, stamped (checked for holes)."""
        return tuple(t.name for t in self.recorded if t.type in STAMPED_TYPES
                     and t.qos.durability is c.Durability.VOLATILE)
