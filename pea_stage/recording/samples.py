"""The fast loop's records in a bag: the ``samples`` topic (std_msgs/Float64MultiArray).

Each message holds n records of F fields, its layout naming both: dim[0] =
("samples", n, n·F), dim[1] = (the comma-separated field names, F, F); the stage
node writes k, t_s, y_m, x_m, xd_m, u_v, s, lateness_s, latency_s, law_s, fault,
xd_dot_m_s (nodes/stage.py). :func:`fast_samples` returns every record once, sorted by
k; :func:`has_samples` says whether a bag holds them.
"""

from __future__ import annotations

import numpy as np

from .errors import BagError, MissingTopicError
from .reader import Bag


def _samples_topic(bag: Bag) -> str:
    matches = [t for t in bag.topics if t == "/samples" or t.endswith("/samples")]
    if len(matches) != 1:
        raise MissingTopicError(f"{bag.path}: expected one samples topic (the fast loop's "
                                f"records), found {matches or 'none'} (topics: "
                                f"{sorted(bag.topics)})")
    return matches[0]


def has_samples(bag: Bag) -> bool:
    return any(t == "/samples" or t.endswith("/samples") for t in bag.topics)


def fast_samples(bag: Bag) -> dict[str, np.ndarray]:
    """Field name → column (SI) of every record on the bag's samples topic, by k;
    a record recorded twice is kept once. BagError if the messages disagree on their
    fields or their layout does not match their data."""
    topic = _samples_topic(bag)
    blocks, names = [], None
    for msg in bag.messages(topic):
        dims = msg.layout.dim
        if len(dims) != 2 or dims[0].size * dims[1].size != len(msg.data):
            raise BagError(f"{bag.path}: {topic}: a message whose layout "
                           f"({[(d.label, d.size) for d in dims]}) does not describe its "
                           f"{len(msg.data)} values")
        fields = tuple(dims[1].label.split(","))
        if names is None:
            names = fields
        elif fields != names:
            raise BagError(f"{bag.path}: {topic}: fields {fields}, expected {names}")
        blocks.append(np.asarray(msg.data, dtype=float).reshape(dims[0].size, dims[1].size))
    if names is None:
        raise BagError(f"{bag.path}: topic {topic} has no messages")
    if "k" not in names:
        raise BagError(f"{bag.path}: {topic}: no field k in {names}")
    records = np.concatenate(blocks)
    k = records[:, names.index("k")]
    _, first = np.unique(k, return_index=True)
    records = records[first]
    return {name: records[:, i] for i, name in enumerate(names)}


__all__ = ["fast_samples", "has_samples"]
