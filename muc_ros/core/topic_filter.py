"""Which topics `muc-ros bag record` and `bag play` take: rosbag2's TopicFilter rules, without rclpy.

A topic is taken when `all` is set, or it is named in `topics`, or `regex` matches part of it
(re.search, like std::regex_search); then it is dropped when named in `exclude_topics` or when
`exclude_regex` matches part of it. Hidden topics (a name part starting with '_') are never taken.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import List, Optional, Sequence


def absolute(topic: str) -> str:
    """'cam0/image' -> '/cam0/image' (topics on the command line may omit the leading slash)."""
    return "/" + topic.lstrip("/")


def compile_regex(pattern: str, option: str) -> Optional["re.Pattern[str]"]:
    """re.compile(pattern) or None for ''; ValueError naming the option for a bad expression."""
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"{option}: '{pattern}' is not a regular expression ({exc})") from None


def is_hidden(topic: str) -> bool:
    """rosbag2's topic_is_hidden: some part of the name starts with an underscore."""
    return any(part.startswith("_") for part in topic.split("/"))


@dataclass
class TopicFilter:
    all: bool = False
    topics: List[str] = field(default_factory=list)
    regex: str = ""
    exclude_regex: str = ""
    exclude_topics: List[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.topics = [absolute(t) for t in self.topics]
        self.exclude_topics = [absolute(t) for t in self.exclude_topics]
        self._regex = compile_regex(self.regex, "--regex")
        self._exclude = compile_regex(self.exclude_regex, "--exclude-regex")

    @property
    def selects_anything(self) -> bool:
        return self.all or bool(self.topics) or self._regex is not None

    def take(self, topic: str) -> bool:
        """Whether `topic` (absolute name) is recorded / played."""
        if is_hidden(topic):
            return False
        if not self.all and topic not in self.topics and not (self._regex and self._regex.search(topic)):
            return False
        if topic in self.exclude_topics:
            return False
        return not (self._exclude and self._exclude.search(topic))

    def select(self, names: Sequence[str]) -> List[str]:
        """The names in `names` that take() accepts, in their order."""
        return [n for n in names if self.take(n)]
