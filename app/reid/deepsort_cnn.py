"""The original DeepSORT feature network of paper Table 2, the 128-d baseline for the ReID ablation.

Table 2 gives shapes for a 3 x 128 x 64 (H x W) pedestrian crop: Conv 1, Conv 2 (32 x 128 x 64), Max Pool 3
(32 x 64 x 32), Residual 4, 5 (32 x 64 x 32), Residual 6, 7 (64 x 32 x 16), Residual 8, 9 (128 x 16 x 8), Dense
128. Fed the paper's vehicle crops, 3 x 64 x 128, the same rows give 32 x 64 x 128, 32 x 32 x 64, 32 x 32 x 64,
64 x 16 x 32 and 128 x 8 x 16; adaptive average pooling (paper 5.1) then the Dense row and L2 normalisation.
"""

from __future__ import annotations

from app.reid.network import Layer, ReidNet

TABLE_2: tuple[Layer, ...] = (
    Layer("conv", 32),  # Conv 1
    Layer("conv", 32),  # Conv 2
    Layer("maxpool", 32, 2),  # Max Pool 3
    Layer("residual", 32),  # Residual 4
    Layer("residual", 32),  # Residual 5
    Layer("residual", 64, 2),  # Residual 6
    Layer("residual", 64),  # Residual 7
    Layer("residual", 128, 2),  # Residual 8
    Layer("residual", 128),  # Residual 9
)
"""Table 2 rows (channels at the paper's width 32); the Dense row is ``dim``."""


class DeepSortCNN(ReidNet):
    """Original DeepSORT CNN (Table 2): (N, 3, 64, 128) float crops -> (N, 128) L2-normalised features.

    width: channels of Conv 1 (32 in the paper); every row scales by ``width / 32``. dim: the Dense row (128).
    """

    arch = "cnn"

    def __init__(self, width: int = 32, dim: int = 128) -> None:
        super().__init__(TABLE_2, dim=dim, width=width)
