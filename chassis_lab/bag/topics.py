"""Which topics a recorder or a replay takes: named ones (empty: all) minus an exclude pattern."""
import re

from ..core.params import ParameterError


def absolute_topic(topic):
    """'/vehicle/state' of 'vehicle/state' (recordings name topics absolutely)."""
    topic = topic.strip()
    return topic if topic.startswith('/') else '/' + topic


class TopicFilter:
    """``topics``: names (absolute or not; empty: every topic); ``exclude``: a regular expression."""

    def __init__(self, topics=(), exclude=''):
        self.topics = {absolute_topic(t) for t in topics}
        try:
            self.exclude = re.compile(exclude) if exclude else None
        except re.error as e:
            raise ParameterError(f'exclude: {exclude!r} is not a regular expression ({e})') from None

    def wants(self, topic):
        if self.topics and topic not in self.topics:
            return False
        return not (self.exclude and self.exclude.search(topic))
