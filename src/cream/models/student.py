"""The condensed real-time student network of Table I (ENet/ERFNet-inspired encoder-decoder)."""

from __future__ import annotations

from collections.abc import Sequence

from torch import Tensor, nn

from cream.models.blocks import (
    FEATURE_CHANNELS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    DepthNet,
    Downsample,
    NetworkError,
    NonBottleneck,
    Normalize,
    Upsample,
    init_weights,
    make_solver,
)


class Student(DepthNet):
    """Table I: encoder at 1/8 resolution, three deconv stages back to full resolution, then the solver.

    Args:
        mean, std: input normalisation applied inside the network (input is RGB in [0, 1]).
        dropout: Dropout2d probability inside every non-bottleneck block (0 disables it).
        nd_kernels: N of the three 128-channel "Non-btl ND (3xN)" blocks; Table I uses (5, 5, 7).
        widths: the 11 widths prune.py may shrink: the inner widths of the 9 non-bottleneck blocks in
            order (4 at 64 and 3 at 128 channels in the encoder, 2 at 64 in the decoder), then the decoder's
            trunk at 1/4 and 1/2 resolution (the channels between its deconvolutions that its block adds
            onto);
            9 entries: those inner widths at Table I's trunks; None: Table I's. The last deconvolution always
            writes 64 channels, so the solver still reads the teacher's tensor and T and TR apply.
    """

    INNER = 9  # widths[:INNER]: the blocks' inner widths; widths[INNER:]: the decoder's two trunks
    FULL_WIDTHS = (FEATURE_CHANNELS,) * 4 + (128,) * 3 + (FEATURE_CHANNELS,) * 2 + (FEATURE_CHANNELS,) * 2

    def __init__(
        self,
        *,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        dropout: float = 0.0,
        nd_kernels: Sequence[int] = (5, 5, 7),
        widths: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        nd_kernels = tuple(int(k) for k in nd_kernels)
        if len(nd_kernels) != 3:
            raise NetworkError(f"nd_kernels needs 3 kernel sizes (Table I: 5, 5, 7), got {list(nd_kernels)}")
        c = FEATURE_CHANNELS
        full = list(self.FULL_WIDTHS)  # a fresh list: self.widths may be it
        widths = full if widths is None else [int(w) for w in widths]
        if len(widths) == self.INNER:  # inner widths only (as before the trunks could be pruned)
            widths += full[self.INNER :]
        if len(widths) != len(full) or not all(1 <= w <= f for w, f in zip(widths, full, strict=True)):
            raise NetworkError(
                f"widths needs 9 inner widths (and optionally the decoder's 2 trunk widths), each in [1, "
                f"Table I's {full}], got {list(widths)}"
            )
        self.widths = widths
        nb, (quarter, half) = iter(widths), widths[self.INNER :]
        self.normalize = Normalize(mean, std)
        self.encoder = nn.Sequential(
            Downsample(3, 16),
            Downsample(16, c),
            *[NonBottleneck(c, kernels=(3, 3), dropout=dropout, mid=next(nb)) for _ in range(4)],
            Downsample(c, 128),
            *[NonBottleneck(128, kernels=(3, k), dropout=dropout, mid=next(nb)) for k in nd_kernels],
        )
        self.decoder = nn.Sequential(
            Upsample(128, quarter),
            NonBottleneck(quarter, kernels=(3, 3), dropout=dropout, mid=next(nb)),
            Upsample(quarter, half),
            NonBottleneck(half, kernels=(3, 3), dropout=dropout, mid=next(nb)),
            Upsample(half, c),
        )
        self.solver = make_solver()
        init_weights(self)
        self.init_solver()

    def _features(self, x: Tensor) -> Tensor:
        return self.decoder(self.encoder(x))

    def table_rows(self) -> list[tuple[str, nn.Module]]:
        """The 16 layers of Table I in order (15 encoder/decoder rows + the solver), with Table I's labels."""
        rows: list[tuple[str, nn.Module]] = []
        for m in [*self.encoder, *self.decoder]:
            if isinstance(m, Downsample):
                rows.append(("Downsample (2x2)", m))
            elif isinstance(m, NonBottleneck):
                k = m.kernels
                rows.append(("Non-btl 1D (3x3)" if k == (3, 3) else f"Non-btl ND ({k[0]}x{k[1]})", m))
            else:
                rows.append(("Deconv (4x4)", m))
        rows.append(("Conv 2D (3x3)", self.solver))
        return rows
