"""The MARVIS network (paper Sec. IV-C): a small UNeXt-style encoder-decoder over gray + LME.

Input channels: the grayscale frame at t in [0, 1], then one LME map per window size (bits).
Encoder: three convolutional stages (CBAM on the pooled outputs of stages 2 and 3) and two
tokenized-MLP stages (CBAM after stage 4), each halving the resolution. Decoder: two tokenized-MLP blocks and three
convolutional blocks, each doubling it, with the matching encoder stage added as a skip.
Output: one logit map, positive = virtual.
The config's downsampling, separable, head_scale and stage2_attention give the faster variants (marvis/nn/networks.py
names them): strided convolutions instead of convolving at full size and pooling, depth-wise separable convolutions,
the head at a quarter of the resolution instead of a half, and no CBAM on stage 2. Their defaults are the paper's
network.
"""

import functools
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

DOWNSAMPLING = 32  # five stages, each halving the resolution
DOWNSAMPLINGS = ("pool", "stride")
HEAD_SCALES = (2, 4)


@dataclass(frozen=True)
class MarvisConfig:
    in_channels: int = 2  # gray + one LME map
    out_channels: int = 1
    conv_widths: tuple[int, int, int] = (16, 32, 128)
    token_widths: tuple[int, int] = (160, 256)
    mlp_ratio: float = 1.0  # hidden width of a tokenized MLP, relative to its token width
    shift_groups: int = 5  # channel groups shifted by -2..2 pixels in the shifted MLP
    cbam_reduction: int = 4  # channel-attention bottleneck = width // reduction
    cbam_kernel: int = 7  # spatial-attention convolution size
    downsampling: str = "pool"  # convolutional stages: "pool" convolves, then max-pools 2x2; "stride": conv stride 2
    separable: bool = False  # every 3x3 conv but stage 1's and CBAM's: depth-wise 3x3, then point-wise 1x1
    stage2_attention: bool = True  # CBAM on stage 2's output (a quarter of the input's resolution)
    head_scale: int = 2  # the last decoder block and the head run at 1/head_scale of the input (2 or 4)

    def __post_init__(self):
        # Widths read back from a JSON checkpoint arrive as lists.
        object.__setattr__(self, "conv_widths", tuple(self.conv_widths))
        object.__setattr__(self, "token_widths", tuple(self.token_widths))
        widths = (*self.conv_widths, *self.token_widths)
        if len(self.conv_widths) != 3 or len(self.token_widths) != 2 or any(w < 1 for w in widths):
            raise ValueError(
                f"conv_widths needs 3 and token_widths 2 positive widths, "
                f"got {self.conv_widths} and {self.token_widths}"
            )
        if self.in_channels < 1 or self.out_channels < 1:
            raise ValueError(f"in_channels and out_channels must be >= 1, got {self.in_channels}, {self.out_channels}")
        if self.shift_groups < 1 or self.shift_groups % 2 == 0:
            raise ValueError(f"shift_groups must be odd and >= 1 (symmetric shifts), got {self.shift_groups}")
        if min(self.conv_widths[2], *self.token_widths) < self.shift_groups:
            raise ValueError(
                f"the tokenized widths (conv_widths[2] and token_widths) must be >= shift_groups={self.shift_groups}, "
                f"got {self.conv_widths[2]} and {self.token_widths}"
            )
        if self.cbam_kernel % 2 == 0:
            raise ValueError(f"cbam_kernel must be odd, got {self.cbam_kernel}")
        if self.downsampling not in DOWNSAMPLINGS or self.head_scale not in HEAD_SCALES:
            raise ValueError(
                f"downsampling must be one of {DOWNSAMPLINGS} and head_scale one of {HEAD_SCALES}, "
                f"got {self.downsampling!r} and {self.head_scale!r}"
            )


def conv_bn_relu(in_channels: int, out_channels: int, stride: int = 1, separable: bool = False) -> nn.Sequential:
    """A 3x3 convolution, BatchNorm and ReLU; separable: a depth-wise 3x3 and a point-wise 1x1 in its place, about
    a ninth of the multiply-accumulates for wide maps. Nothing between the two: with MobileNet's BatchNorm and ReLU
    there as well, marvis-xs reached a val IoU of 0.51 after 10 epochs on the tests' synthetic scene, 0.83 without."""
    if not separable:
        return nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
        )
    return nn.Sequential(
        nn.Conv2d(in_channels, in_channels, 3, stride=stride, padding=1, groups=in_channels, bias=False),
        nn.Conv2d(in_channels, out_channels, 1, bias=False),
        nn.BatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


class CBAM(nn.Module):
    """Convolutional Block Attention Module (Woo et al. 2018): channel, then spatial attention."""

    def __init__(self, channels: int, reduction: int, kernel_size: int):
        super().__init__()
        hidden = max(1, channels // reduction)
        self.channel_mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, 1), nn.ReLU(inplace=True), nn.Conv2d(hidden, channels, 1)
        )
        self.spatial_conv = nn.Conv2d(2, 1, kernel_size, padding=kernel_size // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        channel_logits = self.channel_mlp(x.mean(dim=(2, 3), keepdim=True)) + self.channel_mlp(
            x.amax(dim=(2, 3), keepdim=True)
        )
        x = x * torch.sigmoid(channel_logits)
        pooled = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.spatial_conv(pooled))


def shift_channel_groups(x: torch.Tensor, dim: int, groups: int) -> torch.Tensor:
    """Shift channel group i of a B x C x H x W map by (i - groups // 2) pixels along dim, zero-filled.

    The shift mixes neighbouring tokens before a per-token MLP, UNeXt's cheap stand-in for attention.
    """
    half = groups // 2
    size = x.shape[dim]
    pad = [0, 0, 0, 0]
    pad[0 if dim == 3 else 2] = half
    pad[1 if dim == 3 else 3] = half
    padded = F.pad(x, pad)
    chunks = padded.chunk(groups, dim=1)
    return torch.cat([chunk.narrow(dim, half - (i - half), size) for i, chunk in enumerate(chunks)], dim=1)


def shift_by_convolution(x: torch.Tensor, dim: int, groups: int, channels: int) -> torch.Tensor:
    """shift_channel_groups(x, dim, groups) as one depth-wise convolution with one-hot kernels, for an ONNX export.

    The same values: OpenVINO runs the padding, split, slices and concatenation of the shift in its reference
    (scalar) kernels, a depth-wise convolution in its vectorised ones. `channels` is passed as a number so that an
    exported graph knows the kernel's shape.
    """
    half = groups // 2
    chunk = -(-channels // groups)  # torch.chunk's size: the last chunk may be smaller, and fewer than `groups`
    taps = 2 * half - torch.arange(channels, device=x.device) // chunk  # channel c shifts by its chunk's i - half
    kernel = F.one_hot(taps, 2 * half + 1).to(x.dtype)
    shape, padding = ((channels, 1, 1, -1), (0, half)) if dim == 3 else ((channels, 1, -1, 1), (half, 0))
    return F.conv2d(x, kernel.reshape(shape), padding=padding, groups=channels)


class TokenizedMLPBlock(nn.Module):
    """Paper Eq. 3: width shift, MLP, depth-wise conv, GELU, height shift, MLP, residual, LayerNorm."""

    def __init__(self, dim: int, mlp_ratio: float, shift_groups: int):
        super().__init__()
        hidden = max(1, round(dim * mlp_ratio))
        self.shift_groups = shift_groups
        self.dim, self.hidden = dim, hidden
        self.fc1 = nn.Conv2d(dim, hidden, 1)  # a per-token Linear, kept as a 1x1 conv to avoid reshapes
        self.dwconv = nn.Conv2d(hidden, hidden, 3, padding=1, groups=hidden)
        self.fc2 = nn.Conv2d(hidden, dim, 1)
        self.norm = LayerNorm2d(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.dwconv(self.fc1(self.shift(x, 3, self.dim)))
        y = self.fc2(self.shift(F.gelu(y), 2, self.hidden))
        return self.norm(x + y)

    def shift(self, x: torch.Tensor, dim: int, channels: int) -> torch.Tensor:
        if torch.onnx.is_in_onnx_export():
            return shift_by_convolution(x, dim, self.shift_groups, channels)
        return shift_channel_groups(x, dim, self.shift_groups)


class LayerNorm2d(nn.LayerNorm):
    """LayerNorm over the channels of each pixel (token) of a B x C x H x W map.

    Eager torch normalises channels-last (one fused kernel); an ONNX export reduces over dim 1
    instead (channel_layer_norm, the same values), because the permutes there cost OpenVINO two
    transposes and a reorder per norm.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.onnx.is_in_onnx_export():
            return channel_layer_norm(x, self.weight, self.bias, self.eps)
        return super().forward(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def channel_layer_norm(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, eps: float) -> torch.Tensor:
    """LayerNorm of each pixel's C channels of a B x C x H x W map, reduced over dim 1."""
    centred = x - x.mean(dim=1, keepdim=True)
    variance = centred.square().mean(dim=1, keepdim=True)
    return torch.addcmul(bias[:, None, None], centred * torch.rsqrt(variance + eps), weight[:, None, None])


class TokenizedStage(nn.Module):
    """Overlapping patch embedding (3x3 conv, stride 2; separable: depth-wise and point-wise) then one tokenized-MLP
    block."""

    def __init__(self, in_channels: int, dim: int, config: MarvisConfig):
        super().__init__()
        if config.separable:
            self.embed = nn.Sequential(
                nn.Conv2d(in_channels, in_channels, 3, stride=2, padding=1, groups=in_channels),
                nn.Conv2d(in_channels, dim, 1),
            )
        else:
            self.embed = nn.Conv2d(in_channels, dim, 3, stride=2, padding=1)
        self.embed_norm = LayerNorm2d(dim)
        self.block = TokenizedMLPBlock(dim, config.mlp_ratio, config.shift_groups)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(self.embed_norm(self.embed(x)))


class Marvis(nn.Module):
    """Gray + LME maps (B x in_channels x H x W) -> virtual-region logits (B x out_channels x H x W).

    Any H and W work: the input is padded (edge-replicated) to a multiple of 32 and the logits
    are cropped back.
    """

    def __init__(self, config: MarvisConfig = MarvisConfig()):
        super().__init__()
        self.config = config
        c1, c2, c3 = config.conv_widths
        t4, t5 = config.token_widths
        cbam = dict(reduction=config.cbam_reduction, kernel_size=config.cbam_kernel)
        stride = 2 if config.downsampling == "stride" else 1
        conv = functools.partial(conv_bn_relu, separable=config.separable)
        self.stage1 = conv_bn_relu(config.in_channels, c1, stride)  # two input channels: nothing to separate
        self.stage2 = conv(c1, c2, stride)
        self.stage2_attention = CBAM(c2, **cbam) if config.stage2_attention else nn.Identity()
        self.stage3 = conv(c2, c3, stride)
        self.stage3_attention = CBAM(c3, **cbam)
        self.stage4 = TokenizedStage(c3, t4, config)
        self.stage4_attention = CBAM(t4, **cbam)
        self.stage5 = TokenizedStage(t4, t5, config)
        self.up5 = conv(t5, t4)
        self.up5_block = TokenizedMLPBlock(t4, config.mlp_ratio, config.shift_groups)
        self.up4 = conv(t4, c3)
        self.up4_block = TokenizedMLPBlock(c3, config.mlp_ratio, config.shift_groups)
        self.up3 = conv(c3, c2)
        self.up2 = conv(c2, c1)
        if config.head_scale == 2:
            self.up1 = conv(c1, c1)
        self.head = nn.Conv2d(c1, config.out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            raise ValueError(
                f"expected input B x {self.config.in_channels} x H x W (gray + LME maps), got {tuple(x.shape)}; "
                f"build the model with MarvisConfig(in_channels=...) to match the number of LME windows + 1"
            )
        height, width = x.shape[-2:]
        x = F.pad(x, (0, -width % DOWNSAMPLING, 0, -height % DOWNSAMPLING), mode="replicate")
        # Attention weighs each stage's pooled output: the same role at a quarter of the cost.
        skip1 = self.halve(self.stage1(x))
        skip2 = self.stage2_attention(self.halve(self.stage2(skip1)))
        skip3 = self.stage3_attention(self.halve(self.stage3(skip2)))
        skip4 = self.stage4_attention(self.stage4(skip3))
        y = self.stage5(skip4)
        y = self.up5_block(upsample(self.up5(y)) + skip4)
        y = self.up4_block(upsample(self.up4(y)) + skip3)
        y = upsample(self.up3(y)) + skip2
        if self.config.head_scale == 2:
            y = self.up1(upsample(self.up2(y)) + skip1)
        else:  # the head at a quarter of the resolution: stage 1 only feeds stage 2
            y = self.up2(y)
        # The 1x1 head and bilinear upsampling are both linear, so heading first gives the same
        # logits as upsampling the features first, at 1/c1 of the upsampling work.
        logits = self.head(y)
        for _ in range(self.config.head_scale // 2):
            logits = self.upsample_logits(logits)
        return logits[..., :height, :width]

    def halve(self, x: torch.Tensor) -> torch.Tensor:
        """A convolutional stage's output at half its input's resolution: pooled, or as it is when the stage strides."""
        return x if self.config.downsampling == "stride" else F.max_pool2d(x, 2)

    def upsample_logits(self, logits: torch.Tensor) -> torch.Tensor:
        """Bilinear x2 upsampling of the head's logits, in an ONNX export as phase_upsample.

        Both give the same values; ONNX Runtime and OpenVINO run phase_upsample about twice as fast as
        their one-channel full-resolution resize (an eighth of OpenVINO's INT8 network time), where
        eager torch's own resize is the faster one.
        """
        if torch.onnx.is_in_onnx_export():
            return phase_upsample(logits, self.config.out_channels)
        return upsample(logits)


def upsample(x: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)


def phase_upsample(x: torch.Tensor, channels: int) -> torch.Tensor:
    """upsample(x) for a B x channels x H x W map as a fixed 3x3 convolution to four phases and a pixel shuffle.

    `channels` is passed as a number so that an exported graph knows the kernel's shape.
    """
    phases = bilinear_phase_kernels(x.dtype, x.device).repeat(channels, 1, 1).unsqueeze(1)
    return F.pixel_shuffle(F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), phases, groups=channels), 2)


def bilinear_phase_kernels(dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Bilinear x2 upsampling (align_corners=False) as four 3x3 kernels, one per output phase (row, column).

    An even output row lies a quarter pixel above its source row (0.25 above + 0.75 own), an odd one a
    quarter below (0.75 own + 0.25 below); the 2-D kernels are the outer products, in pixel_shuffle's order.
    """
    even = torch.tensor([0.25, 0.75, 0.0], dtype=dtype, device=device)
    odd = even.flip(0)
    return torch.stack([torch.outer(row, column) for row in (even, odd) for column in (even, odd)])


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
