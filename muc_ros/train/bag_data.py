"""Training pairs from recorded bags: ViewEstimate topics plus a BodyGroundTruth topic.

A bag made by running the encoders over one's own multi-view dataset (e.g. RICH, Human3.6M) and
recording `*/view_estimate` together with `ground_truth` trains and evaluates with the same
commands as the simulator. Views are matched to the ground truth of the same header stamp.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Dict, Iterator, List, Tuple

from muc_ros.geometry.types import BodyGroundTruth, ViewEstimate

VIEW_TYPE = "muc_msgs/msg/ViewEstimate"
TRUTH_TYPE = "muc_msgs/msg/BodyGroundTruth"


def pairs_from_bag(path: str) -> Iterator[Tuple[List[ViewEstimate], BodyGroundTruth]]:
    """(views sorted by camera id, ground truth) per ground-truth stamp that has at least one view."""
    from muc_ros.bag import convert
    from muc_ros.bag.io import BagError, BagReader

    views: Dict[int, List[ViewEstimate]] = defaultdict(list)
    truths: Dict[int, BodyGroundTruth] = {}
    with BagReader(path, verify=True) as reader:
        types = {t.name: t.msgtype for t in reader.topics}
        view_topics = [n for n, t in types.items() if t == VIEW_TYPE]
        truth_topics = [n for n, t in types.items() if t == TRUTH_TYPE]
        if not view_topics or not truth_topics:
            raise BagError(f"{path}: training needs {VIEW_TYPE} topics and a {TRUTH_TYPE} topic; "
                           f"found {', '.join(f'{n} ({t})' for n, t in sorted(types.items())) or 'no topics'}")
        for message in reader.messages(view_topics + truth_topics):
            msg = reader.deserialize(message)
            if message.msgtype == VIEW_TYPE:
                view = convert.view_from_msg(msg)
                views[view.stamp_ns].append(view)
            else:
                gt = convert.ground_truth_from_msg(msg)
                truths[gt.stamp_ns] = gt
    for stamp in sorted(truths):
        if views.get(stamp):
            yield sorted(views[stamp], key=lambda v: v.camera_id), truths[stamp]
