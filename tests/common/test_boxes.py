import numpy as np

from app.common.boxes import box_iou


def test_iou_values_by_hand() -> None:
    a = np.array([[0, 0, 10, 10], [0, 0, 0, 5]], float)  # second box has zero width
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]], float)
    iou = box_iou(a, b)
    assert iou.shape == (2, 3)
    # Half-overlapping squares: intersection 50, union 150.
    np.testing.assert_allclose(iou[0], [1.0, 50 / 150, 0.0])
    np.testing.assert_array_equal(iou[1], 0.0)


def test_iou_empty_shapes() -> None:
    assert box_iou(np.zeros((0, 4)), np.zeros((3, 4))).shape == (0, 3)
    assert box_iou(np.zeros((2, 4)), np.zeros((0, 4))).shape == (2, 0)
