"""The collision networks: the paper's dilated FCN LeNet and the two LeNet baselines.

Every model takes ``(B, 1, H, W)`` trinary occupancy (FREE 0, UNKNOWN 0.5, OCCUPIED 1) with
``H, W >= n`` and returns ``(B, 2, H - n + 1, W - n + 1)`` logits (free, collision): output
``[u, v]`` classifies the ``n x n`` window whose top-left input cell is ``[u, v]``, i.e. the
pose at input cell ``[u + n // 2, v + n // 2]``. On an ``n x n`` patch the output is ``1 x 1``:
the same network trains as a patch classifier and segments whole maps (paper Sec. III).

- :class:`DilatedFCNLeNet` (DESIGN.md 6): dilated convolutions instead of pooling, so one
  pass gives a full-resolution map.
- :class:`LeNetPatch`: the original LeNet (2 x 2 max pooling), run window by window on big
  inputs (the paper's slow "patch classification" baseline).
- :class:`FCNLeNet`: the same LeNet weights run convolutionally; pooling makes its output
  stride 4, and bilinear x4 upsampling brings it back to full resolution.
- :class:`StudentNet` (beyond the paper): one pass over the unrotated map, trained to give
  the dilated FCN's maximum over 8 headings (``orientation_free``: segmentation runs it once).

All three name their parameters ``conv1, conv2, fc1, fc2, fc3``; the two LeNets share shapes,
so a trained :class:`LeNetPatch` state dict loads into :class:`FCNLeNet` and vice versa.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from navstack.errors import ConfigError
from navstack.learning.modelnames import MAX_INPUT_SIZE as MAX_INPUT_SIZE
from navstack.learning.modelnames import MIN_INPUT_SIZE as MIN_INPUT_SIZE
from navstack.learning.modelnames import MODEL_TYPES as MODEL_TYPES
from navstack.learning.modelnames import canonical_model_type, check_input_size


def fc1_kernel(n: int) -> int:
    """Kernel size k = n / 4 - 3 of the convolutionalised fc1 layer for input size n."""
    return check_input_size(n) // 4 - 3


class CollisionNet(nn.Module):
    """Base class: a network mapping ``(B, 1, H, W)`` occupancy to ``(B, 2, H-n+1, W-n+1)``.

    ``output_stride`` is the spacing of the outputs the network computes itself (4 for the
    pooled FCN, which interpolates the rest); a segmentation that tiles a big map keeps tile
    offsets multiples of it.
    """

    model_type: str = ""
    output_stride: int = 1

    def __init__(self, n: int) -> None:
        super().__init__()
        self.input_size = check_input_size(n)

    def _check_input(self, x: torch.Tensor) -> None:
        n = self.input_size
        if x.dim() != 4 or x.shape[1] != 1 or x.shape[-2] < n or x.shape[-1] < n:
            raise ValueError(
                f"{type(self).__name__}({n}) expects (B, 1, H, W) input with H, W >= {n}, "
                f"got {tuple(x.shape)}"
            )

    def extra_repr(self) -> str:
        return f"input_size={self.input_size}"


class DilatedFCNLeNet(CollisionNet):
    """The paper's network (Fig. 3, DESIGN.md 6); receptive field exactly n, output stride 1.

    conv1 5x5 d1 6 -> conv2 5x5 d2 16 -> fc1 kxk d4 120 (k = n/4 - 3) -> fc2 2x2 d2 21 ->
    fc3 2x2 d1 2, ReLU after all but fc3. Field: 1 + 4 + 8 + 4(k - 1) + 2 + 1 = 4k + 12 = n.
    """

    model_type = "dilated_fcn_lenet"

    def __init__(self, n: int = 60) -> None:
        super().__init__(n)
        k = fc1_kernel(n)
        self.conv1 = nn.Conv2d(1, 6, kernel_size=5, dilation=1)
        self.conv2 = nn.Conv2d(6, 16, kernel_size=5, dilation=2)
        self.fc1 = nn.Conv2d(16, 120, kernel_size=k, dilation=4)
        self.fc2 = nn.Conv2d(120, 21, kernel_size=2, dilation=2)
        self.fc3 = nn.Conv2d(21, 2, kernel_size=2, dilation=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) occupancy -> (B, 2, H - n + 1, W - n + 1) logits."""
        self._check_input(x)
        x = F.relu(self.conv1(x))
        x = F.relu(self.conv2(x))
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x)


class _LeNet(CollisionNet):
    """The original LeNet as an FCN: conv 5x5 6, pool, conv 5x5 16, pool, conv kxk 120,
    conv 1x1 84, conv 1x1 2. On an (n + 4m) input it computes (m + 1) outputs, stride 4."""

    def __init__(self, n: int = 60) -> None:
        super().__init__(n)
        k = fc1_kernel(n)
        self.conv1 = nn.Conv2d(1, 6, kernel_size=5)
        self.conv2 = nn.Conv2d(6, 16, kernel_size=5)
        self.fc1 = nn.Conv2d(16, 120, kernel_size=k)
        self.fc2 = nn.Conv2d(120, 84, kernel_size=1)
        self.fc3 = nn.Conv2d(84, 2, kernel_size=1)

    def coarse(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) -> (B, 2, (H - n) // 4 + 1, (W - n) // 4 + 1) logits of the windows
        whose top-left cells are multiples of 4 (the pooling grid)."""
        x = F.max_pool2d(F.relu(self.conv1(x)), 2)
        x = F.max_pool2d(F.relu(self.conv2(x)), 2)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.fc3(x)


class LeNetPatch(_LeNet):
    """Original LeNet classifying one patch at a time; on a big input every n x n window is
    cut out and classified separately (the paper's patch-classification baseline)."""

    model_type = "lenet"

    #: Windows classified per batch when a big input is processed patch by patch.
    patch_batch: int = 2048

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) -> (B, 2, H - n + 1, W - n + 1) logits, one window at a time."""
        self._check_input(x)
        n = self.input_size
        b, _, h, w = x.shape
        ho, wo = h - n + 1, w - n + 1
        if ho == 1 and wo == 1:
            return self.coarse(x)
        out = x.new_empty((b, 2, ho * wo))
        flat_rows = torch.arange(ho * wo, device=x.device)
        for bi in range(b):
            img = x[bi, 0]
            for s in range(0, ho * wo, self.patch_batch):
                idx = flat_rows[s : s + self.patch_batch]
                u, v = idx // wo, idx % wo
                win = img.unfold(0, n, 1).unfold(1, n, 1)[u, v]  # (m, n, n) copies only these
                out[bi, :, s : s + len(idx)] = self.coarse(win[:, None])[:, :, 0, 0].T
        return out.view(b, 2, ho, wo)


def upsample_stride4(coarse: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    """(B, C, h, w) values at output positions 0, 4, 8, ... -> (B, C, rows, cols) bilinear.

    Output ``p`` reads the coarse coordinate ``p / 4``, so every computed value stays where its
    window is (``p = 4 o`` returns coarse ``o`` exactly); past the last coarse sample the edge
    value is held. (``F.interpolate(scale_factor=4)`` would shift the map by 1.5 cells.)
    """
    h, w = coarse.shape[-2:]
    # align_corners=True onto 4 (h - 1) + 1 samples puts output p at coarse p / 4 exactly
    up = F.interpolate(coarse, size=(4 * h - 3, 4 * w - 3), mode="bilinear", align_corners=True)
    up = up[..., :rows, :cols]
    pad_r, pad_c = rows - up.shape[-2], cols - up.shape[-1]
    if pad_r > 0 or pad_c > 0:
        up = F.pad(up, (0, max(pad_c, 0), 0, max(pad_r, 0)), mode="replicate")
    return up


class FCNLeNet(_LeNet):
    """Original LeNet weights run as an FCN over the map, stride 4, bilinear x4 upsampling
    (the paper's fast, coarse baseline). On an n x n patch it equals :class:`LeNetPatch`."""

    model_type = "fcn_lenet"
    output_stride = 4

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) -> (B, 2, H - n + 1, W - n + 1) logits, exact at multiples of 4."""
        self._check_input(x)
        n = self.input_size
        return upsample_stride4(self.coarse(x), x.shape[-2] - n + 1, x.shape[-1] - n + 1)


class StudentNet(CollisionNet):
    """A single-pass network distilled from the dilated FCN's 8-heading maximum (beyond the
    paper): six 3 x 3 convolutions with dilations 1, 2, 4, 8, 16, 16 (receptive field
    95 cells, which covers the teacher's 60-cell window at every heading: 30 * sqrt(2) < 47)
    and two 1 x 1 layers. It sees the map unrotated and answers for the worst heading, so
    segmentation runs it once instead of 8 times. ``widths`` are the six convolutions' output
    channels (a checkpoint's are read from its tensors). ``input_size`` is 96: the first input
    row and column are not read, so output ``[u, v]`` is the pose at ``[u + 48, v + 48]`` as
    for the other networks."""

    model_type = "student"
    orientation_free = True
    #: The only input size: the receptive field is fixed by the dilations.
    INPUT_SIZE = 96
    DILATIONS = (1, 2, 4, 8, 16, 16)
    #: The bundled student's widths (the first student's were 24, 24, 32, 32, 32, 32).
    WIDTHS = (32, 32, 48, 48, 48, 48)
    MAX_WIDTH = 512

    def __init__(self, n: int = INPUT_SIZE, *, widths: Sequence[int] | None = None) -> None:
        if n != self.INPUT_SIZE:
            raise ConfigError(f"input_size: the student network's is {self.INPUT_SIZE}, got {n}")
        super().__init__(n)
        widths = tuple(self.WIDTHS if widths is None else widths)
        if len(widths) != len(self.DILATIONS) or not all(
            isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= self.MAX_WIDTH
            for w in widths
        ):
            raise ConfigError(
                f"widths: the student needs {len(self.DILATIONS)} integers in "
                f"[1, {self.MAX_WIDTH}], got {list(widths)}"
            )
        self.widths = widths
        chans = (1, *widths)
        self.convs = nn.ModuleList(
            nn.Conv2d(chans[i], chans[i + 1], kernel_size=3, dilation=d)
            for i, d in enumerate(self.DILATIONS)
        )
        self.head = nn.Conv2d(chans[-1], 32, kernel_size=1)
        self.out = nn.Conv2d(32, 2, kernel_size=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) occupancy -> (B, 2, H - 95, W - 95) logits (heading-free)."""
        return self.head_logits(self.features(x))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 1, H, W) occupancy -> (B, C, H - 95, W - 95): the convolutions' output, what
        the 1 x 1 head classifies (online learning tunes the head alone)."""
        self._check_input(x)
        x = x[..., 1:, 1:]
        for conv in self.convs:
            x = F.relu(conv(x))
        return x

    def head_logits(self, features: torch.Tensor) -> torch.Tensor:
        """(B, C, h, w) :meth:`features` -> (B, 2, h, w) logits."""
        return self.out(F.relu(self.head(features)))

    def head_parameters(self):
        """The parameters of the 1 x 1 head (what a heading-free fine-tune changes)."""
        return [*self.head.parameters(), *self.out.parameters()]

    def extra_repr(self) -> str:
        return f"input_size={self.input_size}, widths={list(self.widths)}"


def architecture(model_type: str, shapes: Mapping[str, Sequence[int]]) -> dict[str, Any]:
    """The constructor keywords a state dict's tensor ``shapes`` imply for ``model_type``
    beyond its input size: a student's widths (its convolutions' output channels); {} for
    the other networks, whose shapes follow from the input size alone."""
    if canonical_model_type(model_type) != "student":
        return {}
    widths = []
    for i in range(len(StudentNet.DILATIONS)):
        shape = shapes.get(f"convs.{i}.weight")
        if shape is None or len(shape) != 4:
            return {}  # let the shape check name what is missing
        widths.append(int(shape[0]))
    return {"widths": tuple(widths)}


_CLASSES: dict[str, type[CollisionNet]] = {
    "dilated_fcn_lenet": DilatedFCNLeNet,
    "lenet": LeNetPatch,
    "fcn_lenet": FCNLeNet,
    "student": StudentNet,
}


def build_model(model_type: str, n: int = 60, **arch: Any) -> CollisionNet:
    """A freshly initialised network of ``model_type`` (see :data:`MODEL_TYPES`) for n x n
    patches, with the keywords of :func:`architecture` (a student's ``widths``); ConfigError
    for an unknown type or a bad n."""
    return _CLASSES[canonical_model_type(model_type)](check_input_size(n), **arch)


def expected_shapes(model_type: str, n: int, **arch: Any) -> dict[str, tuple[int, ...]]:
    """{state-dict key: tensor shape} of ``model_type`` at input size n (and the keywords of
    :func:`architecture`), no weights built."""
    with torch.device("meta"):
        model = build_model(model_type, n, **arch)
    return {k: tuple(v.shape) for k, v in model.state_dict().items()}


def conv_flops(model: CollisionNet, rows: int, cols: int) -> int:
    """Floating-point operations (2 x multiply-accumulates) of the conv layers of one pass
    of ``model`` over a (rows, cols) input, as :meth:`forward` computes them (LeNetPatch
    counts every window separately); bias adds, ReLU and pooling are not counted."""
    n = model.input_size
    if isinstance(model, StudentNet):
        total, h, w = 0, rows - 1, cols - 1
        for conv in (*model.convs, model.head, model.out):
            kh, kw = conv.kernel_size
            h, w = h - conv.dilation[0] * (kh - 1), w - conv.dilation[1] * (kw - 1)
            total += 2 * h * w * conv.out_channels * conv.in_channels * kh * kw
        return total
    if isinstance(model, LeNetPatch) and (rows > n or cols > n):
        return (rows - n + 1) * (cols - n + 1) * conv_flops(model, n, n)
    total = 0
    h, w = rows, cols
    for name in ("conv1", "conv2", "fc1", "fc2", "fc3"):
        conv: nn.Conv2d = getattr(model, name)
        kh, kw = conv.kernel_size
        dh, dw = conv.dilation
        h, w = h - dh * (kh - 1), w - dw * (kw - 1)
        total += 2 * h * w * conv.out_channels * conv.in_channels * kh * kw
        if isinstance(model, _LeNet) and name in ("conv1", "conv2"):
            h, w = h // 2, w // 2
    return total
