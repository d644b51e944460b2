r"""``OracleTask``: a :class:`~bevlab.tasks.BEVSegmentationTask` whose predictions are an oracle's.

So ``bevlab validate`` / ``test`` score the very predictions ``bevlab ceiling`` scores::

    bevlab validate --config configs/quickstart.yaml --model.class_path bevlab.evaluation.OracleTask \
        --model.init_args.oracle img_temp --data.init_args.image_label_stride 1 --results img_temp.json

(``bevlab ceiling`` reads the image-level labels at stride 1; give validate the same.) Nothing is trained: the
network's weights are never used.
"""

from __future__ import annotations

from typing import Literal

from bevlab.evaluation.oracle import OracleNet
from bevlab.tasks import BEVSegmentationTask

OracleName = Literal["img", "img_temp", "img8", "img8_temp", "bev4"]


class OracleTask(BEVSegmentationTask):
    """The model configured as usual (geometry, classes, aggregator, thresholds), predicting with an oracle.

    Args:
        oracle: which oracle predicts (:data:`bevlab.evaluation.ORACLES`).
        **kwargs: the arguments of :class:`~bevlab.tasks.BEVSegmentationTask`.
    """

    def __init__(self, oracle: OracleName = "bev4", **kwargs) -> None:
        """Build the task as configured, then replace its network by the oracle built from it."""
        super().__init__(**kwargs)
        self.oracle = oracle
        self.net = OracleNet.from_net(self.net, oracle)


__all__ = ["OracleTask"]
