"""Lockstep bookkeeping: which command topics have answered the state of the current step."""


class LockstepGate:
    """Collects, for one step at a time, one command per required topic stamped with that step."""

    def __init__(self, topics):
        self.topics = tuple(topics)
        self.stamp_ns = None
        self._got = {}
        self.stale = 0    #: answers for another step than the current one (ignored)

    def expect(self, stamp_ns):
        """Start waiting for the answers to the state stamped ``stamp_ns``."""
        self.stamp_ns = stamp_ns
        self._got = {}

    def offer(self, topic, stamp_ns, value):
        """Offer a decoded command; True if it is the first answer of its topic for this step."""
        if topic not in self.topics or stamp_ns != self.stamp_ns or topic in self._got:
            self.stale += stamp_ns != self.stamp_ns
            return False
        self._got[topic] = value
        return True

    @property
    def complete(self):
        """Every required topic has answered the current step."""
        return len(self._got) == len(self.topics)

    def missing(self):
        """Required topics that have not answered yet."""
        return [t for t in self.topics if t not in self._got]

    def value(self, topic):
        """The command a topic gave for the current step."""
        return self._got[topic]
