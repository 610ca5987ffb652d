"""The improved ResNet36 of paper Table 3: DeepSORT's feature network made deeper, up to 512 channels.

How Table 3 is read (its Output column is channels x H x W). The table cannot be taken literally: its Max Pool
row (32 x 128 x 128) is larger than the conv output it pools (32 x 128 x 64), and from Max Pool on every shape is
square, though the paper feeds crops 64 high and 128 wide (5.1). What the rows do agree on is the channels
(32, 32, 32 | 32 | 64, 64 | 128, 128 | 256, 256 | 512, 512) and where the resolution halves: Residual 5, 7, 9 and 11
(128 -> 64 -> 32 -> 16 -> 8), while Residual 4, 6, 8, 10, 12 keep it. The Max Pool row is read like Table 2's
(and as its name says): a 3x3 pool of stride 2. For an input of 3 x 64 x 128 (H x W) the shapes are::

    Conv 1        32 x 64 x 128        Residual 8    128 x  8 x 16
    Conv 2        32 x 64 x 128        Residual 9    256 x  4 x  8
    Max Pool 3    32 x 32 x 64         Residual 10   256 x  4 x  8
    Residual 4    32 x 32 x 64         Residual 11   512 x  2 x  4
    Residual 5    64 x 16 x 32         Residual 12   512 x  2 x  4
    Residual 6    64 x 16 x 32         adaptive average pool -> 512
    Residual 7   128 x  8 x 16         Dense 512, then L2 normalisation

Each Residual row is one basic block (two 3x3 convs), as each Residual row of Table 2 is in DeepSORT. The
literal "128 stays 128" reading of the Max Pool row (stride 1, 4x the compute) is a one-row change of the table:
``ReidNet(TABLE_3[:2] + (Layer("maxpool", 32, 1),) + TABLE_3[3:], dim=512)``.
"""

from __future__ import annotations

from app.reid.network import Layer, ReidNet

TABLE_3: tuple[Layer, ...] = (
    Layer("conv", 32),  # Conv 1
    Layer("conv", 32),  # Conv 2
    Layer("maxpool", 32, 2),  # Max Pool 3
    Layer("residual", 32),  # Residual 4
    Layer("residual", 64, 2),  # Residual 5
    Layer("residual", 64),  # Residual 6
    Layer("residual", 128, 2),  # Residual 7
    Layer("residual", 128),  # Residual 8
    Layer("residual", 256, 2),  # Residual 9
    Layer("residual", 256),  # Residual 10
    Layer("residual", 512, 2),  # Residual 11
    Layer("residual", 512),  # Residual 12
)
"""Table 3 rows (channels at the paper's width 32); the Dense row is ``dim``."""


class ResNet36(ReidNet):
    """Improved ResNet36 (Table 3): (N, 3, 64, 128) float crops -> (N, 512) L2-normalised features.

    width: channels of Conv 1 (32 in the paper); every row scales by ``width / 32``. dim: the Dense row (512).
    """

    arch = "resnet36"

    def __init__(self, width: int = 32, dim: int = 512) -> None:
        super().__init__(TABLE_3, dim=dim, width=width)
